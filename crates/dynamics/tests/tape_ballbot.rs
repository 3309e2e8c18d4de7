//! The ballbot traced from CasADi expressions and run as tapes reproduces the native
//! num-dual model: `f`, Jacobian and Hessian, single and batched, and the structure.

mod common;

use common::tape_text::{ballbot_tape, ballbot_tapes};
use rusttraj_dynamics::tape::Strided;
use rusttraj_dynamics::{Ballbot, Dynamics};

/// A small deterministic generator (no test dependency on a RNG crate).
fn points(count: usize, width: usize, scale: f64, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..count * width)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            scale * (2.0 * ((s >> 11) as f64 / (1u64 << 53) as f64) - 1.0)
        })
        .collect()
}

fn assert_close(what: &str, got: &[f64], want: &[f64], rel: f64) {
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= rel * w.abs().max(1.0),
            "{what}[{k}]: tape {g:e}, native {w:e}"
        );
    }
}

#[test]
fn tapes_reproduce_the_native_ballbot() {
    let (tape, native) = (ballbot_tapes(), Ballbot::default());
    let count = 50;
    let zs = points(count, 13, 1.2, 7);
    let lams = points(count, 10, 2.0, 11);
    let (nx, nz) = (10, 13);
    let mut want = (vec![0.0; nx], vec![0.0; nx * nz], vec![0.0; nz * nz]);
    let mut got = want.clone();
    for p in 0..count {
        let (x, u) = (&zs[p * nz..p * nz + nx], &zs[p * nz + nx..(p + 1) * nz]);
        let lam = &lams[p * nx..(p + 1) * nx];
        native.jacobian(x, u, &mut want.0, &mut want.1);
        native.hessian(x, u, lam, &mut want.2);
        tape.jacobian(x, u, &mut got.0, &mut got.1);
        tape.hessian(x, u, lam, &mut got.2);
        assert_close("f", &got.0, &want.0, 1e-12);
        assert_close("jacobian", &got.1, &want.1, 1e-12);
        assert_close("hessian", &got.2, &want.2, 1e-11);
        tape.f(x, u, &mut got.0);
        assert_close("f alone", &got.0, &want.0, 1e-12);
    }
    // Batched evaluation equals the single-point one exactly.
    let (mut f, mut jac, mut hess) = (
        vec![0.0; count * nx],
        vec![0.0; count * nx * nz],
        vec![0.0; count * nz * nz],
    );
    tape.jacobian_many(&zs, &mut f, &mut jac);
    tape.hessian_many(&zs, &lams, &mut hess);
    for p in [0, 17, count - 1] {
        let (x, u) = (&zs[p * nz..p * nz + nx], &zs[p * nz + nx..(p + 1) * nz]);
        tape.jacobian(x, u, &mut got.0, &mut got.1);
        tape.hessian(x, u, &lams[p * nx..(p + 1) * nx], &mut got.2);
        assert_eq!(&f[p * nx..(p + 1) * nx], &got.0[..]);
        assert_eq!(&jac[p * nx * nz..(p + 1) * nx * nz], &got.1[..]);
        assert_eq!(&hess[p * nz * nz..(p + 1) * nz * nz], &got.2[..]);
    }
}

#[test]
fn tape_patterns_cover_the_native_patterns() {
    // CasADi's structural patterns may keep entries that cancel to zero at every point
    // (the native patterns come from probing values), never fewer.
    let (tape, native) = (ballbot_tapes(), Ballbot::default());
    let covers = |t: Vec<bool>, n: Vec<bool>| t.iter().zip(&n).all(|(t, n)| *t || !*n);
    assert!(covers(tape.jacobian_pattern(), native.jacobian_pattern()));
    assert!(covers(tape.hessian_pattern(), native.hessian_pattern()));
    assert_eq!(tape.planar_position(), native.planar_position());
}

#[test]
fn optimised_casadi_tapes_give_the_same_values() {
    // CasADi's tapes as read against the optimised ones the model keeps: the same entries
    // written with the same values, bit for bit, from fewer instructions.
    let (nx, nz, count) = (10, 13, 45);
    let zs = points(count, nz, 1.2, 3);
    let lams = points(count, nx, 2.0, 5);
    let [x, u] = Strided::state_and_input(&zs, nx, nz);
    let lam = Strided {
        data: &lams,
        offset: 0,
        stride: nx,
    };
    let none = Strided {
        data: &[],
        offset: 0,
        stride: 0,
    };
    for name in ["f", "jacobian", "hessian"] {
        let raw = ballbot_tape(name);
        let optimised = raw.optimised();
        assert!(
            optimised.len() < raw.len(),
            "{name}: {} of {}",
            optimised.len(),
            raw.len()
        );
        let args: Vec<Strided> = match name {
            "hessian" => vec![x, u, lam, none],
            _ => vec![x, u, none],
        };
        let run = |t: &rusttraj_dynamics::Tape| {
            let mut outs: Vec<Vec<f64>> = t
                .outputs()
                .iter()
                .map(|&n| vec![f64::NAN; count * n])
                .collect();
            let mut slices: Vec<&mut [f64]> = outs.iter_mut().map(|o| o.as_mut_slice()).collect();
            t.eval_many(count, &args, &mut slices);
            outs.concat()
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(run(&raw), run(&optimised), "{name}");
    }
}
