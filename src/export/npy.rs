//! NumPy `.npy` (format version 1.0) encoding of row-major arrays, as SCENE_FORMAT.md asks for
//! the auxiliary outputs: depth `<f4`, steps `<u4`, normals `<f4` of shape (H, W, 3).

/// Encodes a little-endian array with the given dtype (`<f4`, `<u4`) and shape.
pub fn encode(dtype: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_str = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header =
        format!("{{'descr': '{dtype}', 'fortran_order': False, 'shape': {shape_str}, }}");
    // Magic (6) + version (2) + header length (2) + header + '\n' is a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

pub fn f32_array(shape: &[usize], values: impl Iterator<Item = f32>) -> Vec<u8> {
    let data: Vec<u8> = values.flat_map(f32::to_le_bytes).collect();
    encode("<f4", shape, &data)
}

pub fn u32_array(shape: &[usize], values: impl Iterator<Item = u32>) -> Vec<u8> {
    let data: Vec<u8> = values.flat_map(u32::to_le_bytes).collect();
    encode("<u4", shape, &data)
}

/// Decodes an array written by this module: (dtype, shape, data bytes). For tests and tools.
pub fn decode(bytes: &[u8]) -> Option<(String, Vec<usize>, &[u8])> {
    if bytes.len() < 10 || &bytes[..8] != b"\x93NUMPY\x01\x00" {
        return None;
    }
    let hl = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(bytes.get(10..10 + hl)?).ok()?;
    let descr = header
        .split("'descr': '")
        .nth(1)?
        .split('\'')
        .next()?
        .to_string();
    let shape = header.split("'shape': (").nth(1)?.split(')').next()?;
    let shape: Vec<usize> = shape
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse().ok())
        .collect::<Option<_>>()?;
    Some((descr, shape, &bytes[10 + hl..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_round_trips() {
        let b = f32_array(
            &[2, 3],
            [1.0f32, 2.0, 3.0, 4.0, 5.0, f32::INFINITY].into_iter(),
        );
        let hl = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hl) % 64, 0);
        let (d, s, data) = decode(&b).unwrap();
        assert_eq!(d, "<f4");
        assert_eq!(s, vec![2, 3]);
        assert_eq!(data.len(), 24);
        assert_eq!(
            f32::from_le_bytes(data[20..24].try_into().unwrap()),
            f32::INFINITY
        );
    }
}
