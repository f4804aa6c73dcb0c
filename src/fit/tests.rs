use super::stream::{dot, BLOCK};
use super::*;
use crate::isa::Isa;

/// The textbook block update: each reflection applied to every later column before the
/// next is formed (the update before the panels).
fn flush_plain(st: &mut StreamQr) {
    let (p, q, nb) = (st.p, st.q, st.filled);
    let mut v = [0.0f64; BLOCK];
    for j in 0..p {
        let col = &st.block[j * BLOCK..j * BLOCK + nb];
        let sigma = dot(col, col);
        if sigma == 0.0 {
            continue;
        }
        let alpha = st.r[j * p + j];
        let norm = (alpha * alpha + sigma).sqrt();
        let beta = if alpha > 0.0 { -norm } else { norm };
        let v0 = alpha - beta;
        let tau = (beta - alpha) / beta;
        for (vb, x) in v[..nb].iter_mut().zip(col) {
            *vb = x / v0;
        }
        st.r[j * p + j] = beta;
        for c in j + 1..p + q {
            let top = if c < p { &mut st.r[j * p + c] } else { &mut st.w[j * q + (c - p)] };
            let colc = &mut st.block[c * BLOCK..c * BLOCK + nb];
            let t = tau * (*top + dot(&v[..nb], colc));
            *top -= t;
            for (vb, x) in v[..nb].iter().zip(colc.iter_mut()) {
                *x -= t * vb;
            }
        }
    }
    st.filled = 0;
}

/// The chunk loop lifts whole blocks into the QR block; pushing the samples one at a time
/// through `lift_into` must give the same factors bit for bit (CCK and DMDc, nox or not).
#[test]
fn block_lift_equals_sample_by_sample_pushes() {
    use crate::observables::Kernel;
    for (nox, with_u, m, n) in [(true, false, 3, 1000), (false, false, 9, 4096 + 130), (false, true, 20, 777), (true, true, 1, 64)] {
        let mut rng = crate::rng::MatlabRng::new(m as u32);
        let mut pairs = Pairs { x_t: Vec::new(), x_tp1: Vec::new(), u: Vec::new() };
        for _ in 0..n {
            let z: [f64; 5] = std::array::from_fn(|_| rng.uniform(-2.0, 2.0));
            pairs.x_tp1.push(z.map(|v| v * 0.9 + 0.01));
            pairs.x_t.push(z);
            pairs.u.push(if with_u { rng.uniform(-5.0, 5.0) } else { 0.0 });
        }
        let d = if nox { 4 } else { 5 };
        let centers: Vec<Vec<f64>> = (0..m).map(|_| (0..d).map(|_| rng.uniform(-2.0, 2.0)).collect()).collect();
        for obs in [
            Observables::new(Kernel::Authors, 1.3, nox, &centers).unwrap(),
            Observables::new(Kernel::Gaussian, 0.7, nox, &centers).unwrap().centered(),
            Observables::new(Kernel::Authors, 0.9, nox, &centers).unwrap().with_scale(&vec![0.5; d]).unwrap(),
        ] {
            let mut fast = accumulate(&obs, &pairs, with_u);
            let nl = obs.lifted_dim();
            let off = usize::from(nox);
            let (p, q) = (nl - off + usize::from(with_u), nl - off);
            let mut slow = StreamQr::new(p, q);
            let mut part = StreamQr::new(p, q);
            let (mut psi0, mut psi1) = (vec![0.0; nl + 1], vec![0.0; nl]);
            for s in 0..n {
                obs.lift_into(&pairs.x_t[s], &mut psi0[..nl]);
                obs.lift_into(&pairs.x_tp1[s], &mut psi1);
                psi0[nl] = pairs.u[s];
                part.push(&psi0[off..off + p], &psi1[off..]);
                if (s + 1) % CHUNK == 0 || s + 1 == n {
                    slow.merge(std::mem::replace(&mut part, StreamQr::new(p, q)));
                }
            }
            assert_eq!(fast.factors(), slow.factors(), "nox {nox}, u {with_u}, M {m}");
        }
    }
}

#[test]
fn every_build_of_the_panel_update_gives_the_portable_bits_and_the_textbook_factors() {
    // Every build of the block update (portable, AVX2, AVX-512, simd128: whichever this CPU
    // or wasm build has) against the portable one, bit for bit, and against the textbook
    // update (reflection after reflection) to rounding; p not a multiple of the panel,
    // p + q odd, a last block not a multiple of 8 rows, zero columns (skipped reflections,
    // also the first of a panel) and signed zeros.
    for isa in Isa::available() {
        for (p, q, n) in [(14, 14, 1000), (8, 7, 333), (55, 55, 700), (3, 1, 67), (6, 5, 128), (9, 2, 200)] {
            let mut rng = crate::rng::MatlabRng::new(p as u32);
            let rows: Vec<(Vec<f64>, Vec<f64>)> = (0..n)
                .map(|s| {
                    let mut w: Vec<f64> = (0..p).map(|_| rng.uniform(-1.0, 1.0)).collect();
                    // Columns that are zero in the first blocks, and a -0.0 now and then.
                    if s < 200 {
                        w[p / 2] = if s % 3 == 0 { -0.0 } else { 0.0 };
                        if p > 4 {
                            w[4] = 0.0;
                        }
                    }
                    (w, (0..q).map(|_| rng.uniform(-1.0, 1.0)).collect())
                })
                .collect();
            let (mut a, mut port, mut b) = (StreamQr::new(p, q), StreamQr::new(p, q), StreamQr::new(p, q));
            a.isa = isa;
            port.isa = Isa::Portable;
            for (w, y) in &rows {
                a.push(w, y);
                port.push(w, y);
                // The textbook reference: fill b's block by hand and flush it the plain way.
                let k = b.filled;
                for (j, &x) in w.iter().enumerate() {
                    b.block[j * BLOCK + k] = x;
                }
                for (j, &x) in y.iter().enumerate() {
                    b.block[(p + j) * BLOCK + k] = x;
                }
                b.filled += 1;
                b.samples += 1;
                if b.filled == BLOCK {
                    flush_plain(&mut b);
                }
            }
            a.flush();
            port.flush();
            flush_plain(&mut b);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.r), bits(&port.r), "{isa:?}: p = {p}, q = {q}");
            assert_eq!(bits(&a.w), bits(&port.w), "{isa:?}: p = {p}, q = {q}");
            // The same factors as the textbook order to rounding (both are Householder QRs
            // with the same reflections), relative to the largest entry.
            for (x, y) in [(&a.r, &b.r), (&a.w, &b.w)] {
                let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let err = x.iter().zip(y.iter()).fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
                assert!(err <= 1e-13 * scale, "{isa:?}: p = {p}, q = {q}: {err:e} against {scale:e}");
            }
            // And a QR of the rows: RᵀR = DᵀD, RᵀW = DᵀE.
            let d = DMatrix::from_fn(n, p, |i, j| rows[i].0[j]);
            let e = DMatrix::from_fn(n, q, |i, j| rows[i].1[j]);
            let r = DMatrix::from_row_slice(p, p, &a.r);
            let wm = DMatrix::from_row_slice(p, q, &a.w);
            let (g, h) = (d.transpose() * &d, d.transpose() * &e);
            assert!((r.transpose() * &r - &g).amax() <= 1e-12 * g.amax(), "{isa:?}: p = {p}: RᵀR");
            assert!((r.transpose() * &wm - &h).amax() <= 1e-12 * g.amax(), "{isa:?}: p = {p}: RᵀW");
        }
    }
}

/// The streamed fit against the plain one (Y0, Y1 built whole, `Y1·pinv(Y0)`): CCK and DMDc,
/// with and without x, on the paper's data.
#[test]
fn the_streamed_fit_equals_the_plain_regression() {
    use crate::pipeline::{centers, training_data, TrainConfig};
    use crate::plant::Scenario;
    for (scenario, m) in [(Scenario::WallsSpring, 9), (Scenario::Canonical, 3)] {
        let cfg = TrainConfig::paper(scenario, 2.0, m, 1.1, 6_000, 2);
        let mut rng = crate::rng::MatlabRng::new(2);
        let mut pairs = training_data(&cfg, &mut rng);
        let km = centers(&cfg, &pairs, &mut rng).unwrap();
        let obs = Observables::new(cfg.kernel, cfg.dilation, cfg.nox, &km.rows()).unwrap();
        let cck = fit_cck(&obs, &pairs, 2.0, 0.01, &FitOptions::default()).unwrap();
        let err = reference::relative_error(&cck, &reference::fit_cck(&obs, &pairs, 2.0, 0.01));
        assert!(err < 1e-9, "{scenario:?} CCK: {err:e}");
        // Actuated data for DMDc: a command that varies from sample to sample.
        for (s, u) in pairs.u.iter_mut().enumerate() {
            *u = ((s * 7919) % 23) as f64 - 11.0;
        }
        let dmdc = fit_dmdc(&obs, &pairs, 0.01, &FitOptions::default()).unwrap();
        let err = reference::relative_error(&dmdc, &reference::fit_dmdc(&obs, &pairs, 0.01));
        assert!(err < 1e-9, "{scenario:?} DMDc: {err:e}");
    }
}
