//! [`BodyInertia::balanced`]: the smallest change that makes an inertia physical
//! (`[robot] balance_inertia`).

use nalgebra::{Matrix3, SymmetricEigen};

use super::BodyInertia;

impl BodyInertia {
    /// The body with the smallest change of its inertia that makes it obey the triangle
    /// inequality: in the tensor's principal axes, the two smaller moments are raised by half of
    /// `I3 - I1 - I2` each (so that `I1 + I2 = I3`), the largest, the axes, the mass and the
    /// centre of mass kept. `None` if the body obeys it already. (MuJoCo's `balanceinertia`
    /// instead sets all three moments to their mean, which moves the largest one too.)
    pub fn balanced(&self) -> Option<BodyInertia> {
        let sym = 0.5 * (self.inertia_com + self.inertia_com.transpose());
        let eig = SymmetricEigen::new(sym);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let [a, b, c] = order.map(|k| eig.eigenvalues[k]);
        let deficit = c - a - b;
        if deficit <= 0.0 {
            return None;
        }
        let mut moments = eig.eigenvalues;
        moments[order[0]] += 0.5 * deficit;
        moments[order[1]] += 0.5 * deficit;
        let inertia_com = eig.eigenvectors * Matrix3::from_diagonal(&moments) * eig.eigenvectors.transpose();
        Some(BodyInertia { mass: self.mass, com: self.com, inertia_com })
    }
}
