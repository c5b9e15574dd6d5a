use behave::generate::reach;
use behave::model::checkpoint;
use burn::tensor::Device;

#[test]
fn explore() {
    let device = Device::flex();
    let ck = checkpoint::load(&checkpoint::bundled_path(), &device, None).unwrap();
    let targets = behave::handshake::grid(5, 5);
    let users = behave::handshake::samples(&targets, 1, 1).unwrap();
    let refs: Vec<_> = users.iter().map(|u| &u.features).collect();
    let learned = behave::generate::generate(&ck.generator, &ck.header.model, &refs, &device, |_, _| {});
    for (k, u) in users.iter().enumerate() {
        let t = targets[k];
        let (rb, w) = reach::apply(&learned[k], &u.hands);
        let f = behave::handshake::handshake_frame(&u.hands, &t).unwrap();
        let h = u.hands[f].unwrap();
        let tp = glam::DVec3::new(t.right_m, t.height_m - 0.62, -t.forward_m);
        let sol = behave::robot::arm::reach_right(h.position, &learned[k].angles[f]);
        let wstart = w.iter().position(|&x| x > 0.5).unwrap_or(999);
        let hold: Vec<usize> = u.hands.iter().enumerate().filter_map(|(i, hh)| hh.map(|hh| (i, hh.position.distance(tp)))).filter(|x| x.1 < 0.1).map(|x| x.0).collect();
        let c = reach::cues(&learned[k].angles[f], u.hands[f].as_ref());
        eprintln!("   cues {:?} user h {:.2} held {:.2}", c, h.height_m(), h.held_out_m);
        eprintln!("target {:5.2} {:4.2}: hold frame {f} (len {}) user-target {:.3} w {:.2} w>0.5 from {wstart} gap {:.3} ik-reachable {} ik-gap {:.3} lean {:.2} hold<10cm {:?}..{:?}",
            t.right_m, t.height_m, u.hands.len(), h.position.distance(tp), w[f], behave::robot::arm::right_hand(&rb.angles[f]).distance(h.position), sol.reachable, sol.gap_m, sol.hip_pitch, hold.first(), hold.last());
    }
}

#[test]
fn live_low_high() {
    let ck = checkpoint::load(&checkpoint::bundled_path(), &Device::flex(), None).unwrap();
    let host = behave::model::host::HostGenerator::new(&ck.generator);
    let mut out = vec![];
    for p in ["low", "high"] {
        let mut live = behave::handshake::LiveHandshake::new(1, 1, behave::handshake::preset(p).unwrap(), &ck.header.model).unwrap();
        while live.step(&host) {}
        let f = live.handshake_frame().unwrap();
        let hands = reach::user_hands(&live.user);
        for i in 0..live.frames() { let c = reach::cues(&live.generated[i].clamped(), hands[i].as_ref()); eprintln!("  {p} t{i} w {:.2} {:?} held {:?}", live.reach_weight[i], c, hands[i].map(|h| (h.held_out_m, h.height_m()))); }
        let r = behave::robot::arm::right_hand(&live.reached[f]).y;
        let l = behave::robot::arm::right_hand(&live.generated[f].clamped()).y;
        eprintln!("LIVE {p}: frame {f} reach hand y {r:.3} learned {l:.3} gap {:.3}", live.hand_gap(true)[f]);
        out.push((r, l));
    }
    eprintln!("LIVE reach moved {:.3} learned {:.3} of 0.40", out[1].0 - out[0].0, out[1].1 - out[0].1);
}
