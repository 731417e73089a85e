use kite_core::embodiment::Embodiment;
use kite_core::embodiment::model::Pose64;
use kite_core::geometry::surface::SurfaceProbe;
use kite_core::geometry::tokens::BodyTokens;
use kite_core::geometry::Template;
use kite_core::ik::{dls_ik, IkOptions};
use kite_core::synth::{Sampler, Scratch};
use nalgebra::Point3;

fn main() {
    for name in ["robotiq_2f85", "barrett", "allegro", "wuji"] {
        let body = Embodiment::load(format!("embodiments/{name}.yaml")).unwrap();
        let (t, _) = Template::load_or_build(&body, &kite_core::geometry::default_cache_dir()).unwrap();
        let s = Sampler::new(&body.model, &t);
        let probe = SurfaceProbe::new(&body);
        let plan = body.model.fk_plan::<f64>();
        let mut sc = Scratch::default();
        let n = 200;
        let ex: Vec<_> = (0..n).map(|i| s.example(77, i, &mut sc)).collect();
        let mut line = format!("{name:<14}");
        for count in [32usize, 128, 1024] {
            let toks = BodyTokens::choose(&t, count.min(t.len()));
            for apps in [1usize, 4] {
                let mut err = 0.0; let mut np = 0;
                for e in &ex {
                    let mut q = e.q_init.clone();
                    let mut poses = vec![Pose64::identity(); plan.n_links()];
                    for _ in 0..apps {
                        plan.forward(&q, &mut poses);
                        let skin = t.skin_state(&body.model, &q, &poses);
                        let pts: Vec<Point3<f64>> = toks.indices.iter().map(|&i| t.world_point(&body.model, &poses, skin.as_ref(), i).0).collect();
                        let mut idx = vec![]; let mut tg = vec![];
                        for j in 0..e.k { let c = &e.contacts[j]; let cp = Point3::new(c[0], c[1], c[2]);
                            let (bi, _) = pts.iter().enumerate().map(|(i, p)| (i, (p - cp).norm())).fold((0, f64::MAX), |a, b| if b.1 < a.1 { b } else { a });
                            idx.push(toks.indices[bi]); tg.push(cp); }
                        q = dls_ik(&body.model, &t, &q, &idx, &tg, &IkOptions { max_iterations: 1, ..Default::default() }).q;
                    }
                    plan.forward(&q, &mut poses);
                    let skinned: Vec<Point3<f64>> = if probe.is_skinned() { t.world_all(&body.model, &q, &poses).0 } else { vec![] };
                    for j in 0..e.k { let c = &e.contacts[j]; err += probe.distance(&Point3::new(c[0], c[1], c[2]), &poses, &skinned); np += 1; }
                }
                line += &format!("  {count}pts x{apps}: {:.2}", 1e3 * err / np as f64);
            }
        }
        let mut e0 = 0.0; let mut np = 0; let mut poses = vec![Pose64::identity(); plan.n_links()];
        for e in &ex { plan.forward(&e.q_init, &mut poses); for j in 0..e.k { let c = &e.contacts[j]; e0 += probe.distance(&Point3::new(c[0], c[1], c[2]), &poses, &[]); np += 1; } }
        println!("{line}   q_init {:.2}", 1e3 * e0 / np as f64);
    }
}
