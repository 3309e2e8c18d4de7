//! Exact Jacobians and Hessians against central finite differences at random points, and
//! the declared sparsity patterns against the values.

use num_dual::{Derivative, Dual2SVec64, DualSVec64};
use rusttraj_dynamics::{Ballbot, Dynamics, Quadrotor};

/// A small deterministic generator (no test dependency on a RNG crate).
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn vec(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform(-scale, scale)).collect()
    }
}

fn f_of(model: &dyn Dynamics, z: &[f64]) -> Vec<f64> {
    let nx = model.nx();
    let mut out = vec![0.0; nx];
    model.f(&z[..nx], &z[nx..], &mut out);
    out
}

fn check_jacobian(model: &dyn Dynamics, z: &[f64]) {
    let (nx, nz) = (model.nx(), model.nz());
    let mut f = vec![0.0; nx];
    let mut jac = vec![0.0; nx * nz];
    model.jacobian(&z[..nx], &z[nx..], &mut f, &mut jac);
    let h = 1e-6;
    for j in 0..nz {
        let (mut zp, mut zm) = (z.to_vec(), z.to_vec());
        zp[j] += h;
        zm[j] -= h;
        let (fp, fm) = (f_of(model, &zp), f_of(model, &zm));
        for i in 0..nx {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            let exact = jac[i * nz + j];
            assert!(
                (fd - exact).abs() <= 1e-6 * exact.abs().max(1.0),
                "{}: df{i}/dz{j}: exact {exact:e}, fd {fd:e}",
                model.name()
            );
        }
    }
}

fn check_hessian(model: &dyn Dynamics, z: &[f64], lam: &[f64]) {
    let (nx, nz) = (model.nx(), model.nz());
    let mut hess = vec![0.0; nz * nz];
    model.hessian(&z[..nx], &z[nx..], lam, &mut hess);
    // Differences of the exact gradient of lam . f.
    let grad = |z: &[f64]| {
        let mut f = vec![0.0; nx];
        let mut jac = vec![0.0; nx * nz];
        model.jacobian(&z[..nx], &z[nx..], &mut f, &mut jac);
        (0..nz)
            .map(|j| (0..nx).map(|i| lam[i] * jac[i * nz + j]).sum::<f64>())
            .collect::<Vec<_>>()
    };
    let h = 1e-6;
    for j in 0..nz {
        let (mut zp, mut zm) = (z.to_vec(), z.to_vec());
        zp[j] += h;
        zm[j] -= h;
        let (gp, gm) = (grad(&zp), grad(&zm));
        for i in 0..nz {
            let fd = (gp[i] - gm[i]) / (2.0 * h);
            let exact = hess[i * nz + j];
            assert!(
                (fd - exact).abs() <= 1e-6 * exact.abs().max(1.0),
                "{}: d2/dz{i}dz{j}: exact {exact:e}, fd {fd:e}",
                model.name()
            );
            assert_eq!(
                exact,
                hess[j * nz + i],
                "Hessian not symmetric at ({i}, {j})"
            );
        }
    }
}

fn random_points(model: &dyn Dynamics, rng: &mut Lcg, count: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    (0..count)
        .map(|_| {
            // |angles| <= 1.2 rad keeps away from the pitch singularity at pi/2.
            let z = rng.vec(model.nz(), 1.2);
            let lam = rng.vec(model.nx(), 2.0);
            (z, lam)
        })
        .collect()
}

#[test]
fn jacobians_and_hessians_match_finite_differences() {
    let mut rng = Lcg(42);
    let models: [Box<dyn Dynamics>; 2] =
        [Box::new(Ballbot::default()), Box::new(Quadrotor::default())];
    for model in &models {
        for (z, lam) in random_points(model.as_ref(), &mut rng, 20) {
            check_jacobian(model.as_ref(), &z);
            check_hessian(model.as_ref(), &z, &lam);
        }
    }
}

/// The Hessian of `lam . f` from one plain `Dual2SVec64` seeded on all of `z`
/// (row-major `nz x nz`, not symmetrised): the reference for the traced Hessian tapes.
fn dense_hessian<const NZ: usize>(
    eval: impl FnOnce(&[Dual2SVec64<NZ>], &[Dual2SVec64<NZ>], &mut [Dual2SVec64<NZ>]),
    nx: usize,
    z: &[f64],
    lam: &[f64],
) -> Vec<f64> {
    let mut zd: [Dual2SVec64<NZ>; NZ] = std::array::from_fn(|i| Dual2SVec64::from_re(z[i]));
    for (k, zk) in zd.iter_mut().enumerate() {
        zk.v1 = Derivative::derivative_generic(nalgebra::U1, nalgebra::Const::<NZ>, k);
    }
    let mut fz = vec![Dual2SVec64::<NZ>::from_re(0.0); nx];
    eval(&zd[..nx], &zd[nx..], &mut fz);
    let mut hess = vec![0.0; NZ * NZ];
    for (fi, li) in fz.iter().zip(lam) {
        let v2 = fi
            .v2
            .unwrap_generic(nalgebra::Const::<NZ>, nalgebra::Const::<NZ>);
        for i in 0..NZ {
            for j in 0..NZ {
                hess[i * NZ + j] += li * v2[(i, j)];
            }
        }
    }
    hess
}

fn assert_matches_dense(model: &dyn Dynamics, z: &[f64], lam: &[f64], dense: &[f64]) {
    let (nx, nz) = (model.nx(), model.nz());
    let mut hess = vec![f64::NAN; nz * nz];
    model.hessian(&z[..nx], &z[nx..], lam, &mut hess);
    for i in 0..nz {
        for j in 0..nz {
            let (got, want) = (hess[i * nz + j], dense[i * nz + j]);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{}: d2/dz{i}dz{j}: traced {got:e}, dense {want:e}",
                model.name()
            );
        }
    }
}

#[test]
fn traced_hessians_equal_the_dense_dual2_hessian() {
    let mut rng = Lcg(2024);
    // Other parameters give other tapes: the trace takes each model's own.
    let heavy = [("m_t", 25.0), ("l", 0.23), ("I_zz", 0.3)];
    for ballbot in [Ballbot::default(), Ballbot::with_overrides(&heavy).unwrap()] {
        for (z, lam) in random_points(&ballbot, &mut rng, 20) {
            let dense = dense_hessian::<13>(|x, u, out| ballbot.eval(x, u, out), 10, &z, &lam);
            assert_matches_dense(&ballbot, &z, &lam, &dense);
        }
    }
    let light = [("m", 0.4), ("Izz", 5e-4)];
    for quadrotor in [
        Quadrotor::default(),
        Quadrotor::with_overrides(&light).unwrap(),
    ] {
        for (z, lam) in random_points(&quadrotor, &mut rng, 20) {
            let dense = dense_hessian::<16>(|x, u, out| quadrotor.eval(x, u, out), 12, &z, &lam);
            assert_matches_dense(&quadrotor, &z, &lam, &dense);
        }
    }
}

/// `hessian_many` runs the tape on groups of points (full groups and a shorter last one):
/// every point's block must equal its own `hessian`, bit for bit.
#[test]
fn hessians_of_many_points_equal_single_points() {
    let mut rng = Lcg(99);
    let models: [Box<dyn Dynamics>; 2] =
        [Box::new(Ballbot::default()), Box::new(Quadrotor::default())];
    for model in &models {
        let (nx, nz) = (model.nx(), model.nz());
        for count in [1, 5, 16, 37] {
            let points = random_points(model.as_ref(), &mut rng, count);
            let zs: Vec<f64> = points.iter().flat_map(|(z, _)| z.clone()).collect();
            let lams: Vec<f64> = points.iter().flat_map(|(_, l)| l.clone()).collect();
            let mut many = vec![f64::NAN; count * nz * nz];
            model.hessian_many(&zs, &lams, &mut many);
            for (p, (z, lam)) in points.iter().enumerate() {
                let mut one = vec![f64::NAN; nz * nz];
                model.hessian(&z[..nx], &z[nx..], lam, &mut one);
                assert_eq!(
                    &many[p * nz * nz..(p + 1) * nz * nz],
                    &one[..],
                    "{count} points"
                );
            }
        }
    }
}

/// `f` and its Jacobian from one plain num-dual `DualSVec64` seeded on all of `z`: the
/// reference for the packed column groups.
fn dense_jacobian<const NZ: usize>(
    eval: impl Fn(&[DualSVec64<NZ>], &[DualSVec64<NZ>], &mut [DualSVec64<NZ>]),
    nx: usize,
    z: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let mut zd: [DualSVec64<NZ>; NZ] = std::array::from_fn(|i| DualSVec64::from_re(z[i]));
    for (k, zk) in zd.iter_mut().enumerate() {
        zk.eps = Derivative::derivative_generic(nalgebra::Const::<NZ>, nalgebra::U1, k);
    }
    let mut fz = vec![DualSVec64::<NZ>::from_re(0.0); nx];
    eval(&zd[..nx], &zd[nx..], &mut fz);
    let f = fz.iter().map(|fi| fi.re).collect();
    let jac = fz
        .iter()
        .flat_map(|fi| {
            let eps = fi.eps.unwrap_generic(nalgebra::Const::<NZ>, nalgebra::U1);
            (0..NZ).map(move |j| eps[j])
        })
        .collect();
    (f, jac)
}

fn assert_jacobian_matches_dense(model: &dyn Dynamics, z: &[f64], dense: &(Vec<f64>, Vec<f64>)) {
    let (nx, nz) = (model.nx(), model.nz());
    let mut f = vec![f64::NAN; nx];
    let mut jac = vec![f64::NAN; nx * nz];
    model.jacobian(&z[..nx], &z[nx..], &mut f, &mut jac);
    let close = |got: f64, want: f64| (got - want).abs() <= 1e-12 * want.abs().max(1.0);
    for i in 0..nx {
        assert!(close(f[i], dense.0[i]), "{}: f{i}", model.name());
        for j in 0..nz {
            let (got, want) = (jac[i * nz + j], dense.1[i * nz + j]);
            assert!(
                close(got, want),
                "{}: df{i}/dz{j}: packed {got:e}, num-dual {want:e}",
                model.name()
            );
        }
    }
}

#[test]
fn packed_jacobians_equal_the_dense_num_dual_jacobian() {
    let mut rng = Lcg(99);
    let ballbot = Ballbot::default();
    for (z, _) in random_points(&ballbot, &mut rng, 50) {
        let dense = dense_jacobian::<13>(|x, u, out| ballbot.eval(x, u, out), 10, &z);
        assert_jacobian_matches_dense(&ballbot, &z, &dense);
    }
    let quadrotor = Quadrotor::default();
    for (z, _) in random_points(&quadrotor, &mut rng, 50) {
        let dense = dense_jacobian::<16>(|x, u, out| quadrotor.eval(x, u, out), 12, &z);
        assert_jacobian_matches_dense(&quadrotor, &z, &dense);
    }
}

/// `jacobian_many` at `count` points against the dense num-dual Jacobian of each point.
fn assert_many_jacobians_match_dense<const NZ: usize>(
    model: &dyn Dynamics,
    eval: impl Fn(&[DualSVec64<NZ>], &[DualSVec64<NZ>], &mut [DualSVec64<NZ>]),
    rng: &mut Lcg,
    count: usize,
) {
    let (nx, nz) = (model.nx(), model.nz());
    let points = random_points(model, rng, count);
    let zs: Vec<f64> = points.iter().flat_map(|(z, _)| z.clone()).collect();
    let mut out = vec![f64::NAN; count * nx];
    // stale values where the pattern has zeros must be overwritten
    let mut jac = vec![f64::NAN; count * nx * nz];
    model.jacobian_many(&zs, &mut out, &mut jac);
    let close = |got: f64, want: f64| (got - want).abs() <= 1e-12 * want.abs().max(1.0);
    for (p, (z, _)) in points.iter().enumerate() {
        let (f, dense) = dense_jacobian::<NZ>(&eval, nx, z);
        // `f` bit for bit as `Dynamics::f`: values do not depend on which call made them
        let mut plain = vec![f64::NAN; nx];
        model.f(&z[..nx], &z[nx..], &mut plain);
        assert_eq!(
            &out[p * nx..(p + 1) * nx],
            &plain[..],
            "{}: point {p}",
            model.name()
        );
        for i in 0..nx {
            assert!(
                close(out[p * nx + i], f[i]),
                "{}: point {p} f{i}",
                model.name()
            );
            for j in 0..nz {
                let (got, want) = (jac[(p * nx + i) * nz + j], dense[i * nz + j]);
                assert!(
                    close(got, want),
                    "{} at {count} points: point {p} df{i}/dz{j}: {got:e} vs {want:e}",
                    model.name()
                );
            }
        }
    }
}

#[test]
fn many_point_jacobians_equal_the_dense_num_dual_jacobian() {
    let mut rng = Lcg(123);
    let ballbot = Ballbot::default();
    let quadrotor = Quadrotor::default();
    // below and above the count from which the ballbot uses its traced Jacobian tape
    for count in [3, 8, 37] {
        assert_many_jacobians_match_dense::<13>(
            &ballbot,
            |x, u, out| ballbot.eval(x, u, out),
            &mut rng,
            count,
        );
        assert_many_jacobians_match_dense::<16>(
            &quadrotor,
            |x, u, out| quadrotor.eval(x, u, out),
            &mut rng,
            count,
        );
    }
}

#[test]
fn patterns_cover_every_nonzero() {
    let mut rng = Lcg(7);
    let models: [Box<dyn Dynamics>; 2] =
        [Box::new(Ballbot::default()), Box::new(Quadrotor::default())];
    for model in &models {
        let (nx, nz) = (model.nx(), model.nz());
        let jp = model.jacobian_pattern();
        let hp = model.hessian_pattern();
        let mut f = vec![0.0; nx];
        let mut jac = vec![0.0; nx * nz];
        let mut hess = vec![0.0; nz * nz];
        for (z, lam) in random_points(model.as_ref(), &mut rng, 50) {
            model.jacobian(&z[..nx], &z[nx..], &mut f, &mut jac);
            model.hessian(&z[..nx], &z[nx..], &lam, &mut hess);
            assert!(
                jac.iter().zip(&jp).all(|(v, p)| *p || *v == 0.0),
                "{}: Jacobian pattern",
                model.name()
            );
            assert!(
                hess.iter().zip(&hp).all(|(v, p)| *p || *v == 0.0),
                "{}: Hessian pattern",
                model.name()
            );
        }
        // the patterns are not trivially full: the ballbot's ball angles and the quadrotor's
        // position do not enter f, and inputs enter it at most bilinearly.
        let u0 = nx;
        assert!(
            !hp[u0 * nz + u0],
            "{}: d2f/du0^2 is structurally zero",
            model.name()
        );
    }
}

#[test]
fn overrides_change_the_model_and_unknown_names_fail() {
    let heavy = Ballbot::with_overrides(&[("m_t", 20.0), ("l", 0.21)]).unwrap();
    let x = [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0];
    let u = [0.5, -1.0, 2.0];
    assert_ne!(
        f_of(&heavy, &[x.as_slice(), &u].concat()),
        f_of(&Ballbot::default(), &[x.as_slice(), &u].concat())
    );
    let err = Ballbot::with_overrides(&[("mass", 1.0)])
        .unwrap_err()
        .to_string();
    assert!(err.contains("'mass'") && err.contains("m_t"), "{err}");
    let err = Quadrotor::with_overrides(&[("m", -1.0)])
        .unwrap_err()
        .to_string();
    assert!(err.contains("'m'") && err.contains("positive"), "{err}");
}
