//! Small geometric kernels: closest point on a triangle and its feature.

use nalgebra::Vector3;

/// Which feature of a triangle a closest point lies on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feature {
    /// Inside the face.
    Face,
    /// On the edge opposite vertex `i` (edges 0: v1-v2, 1: v2-v0, 2: v0-v1).
    Edge(u8),
    /// At vertex `i`.
    Vertex(u8),
}

/// Closest point on triangle `(a, b, c)` to `p`, with the feature it lies on
/// (Ericson, *Real-Time Collision Detection*, 2005, §5.1.5).
pub fn closest_point_triangle(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> (Vector3<f64>, Feature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (*a, Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (*b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + ab * v, Feature::Edge(2));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (*c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + ac * w, Feature::Edge(1));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * w, Feature::Edge(0));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, Feature::Face)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_regions() {
        let a = Vector3::new(0.0, 0.0, 0.0);
        let b = Vector3::new(1.0, 0.0, 0.0);
        let c = Vector3::new(0.0, 1.0, 0.0);
        let (q, f) = closest_point_triangle(&Vector3::new(0.2, 0.2, 1.0), &a, &b, &c);
        assert_eq!(f, Feature::Face);
        assert!((q - Vector3::new(0.2, 0.2, 0.0)).norm() < 1e-12);
        let (_, f) = closest_point_triangle(&Vector3::new(-1.0, -1.0, 0.0), &a, &b, &c);
        assert_eq!(f, Feature::Vertex(0));
        let (q, f) = closest_point_triangle(&Vector3::new(0.5, -1.0, 0.0), &a, &b, &c);
        assert_eq!(f, Feature::Edge(2));
        assert!((q - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
    }
}
