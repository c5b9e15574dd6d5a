use behave::data::Dataset;
use behave::model::checkpoint;
use behave::robot::arm;
use behave::robot::kinematics::Side;
use behave::robot::PepperAngles;
use burn::tensor::Device;

fn disp(a: &PepperAngles, side: Side) -> f64 {
    let rest = arm::arm_points(0.0, &PepperAngles::REST.arm(side), side).hand;
    arm::arm_points(0.0, &a.arm(side), side).hand.distance(rest) / arm::max_reach_m()
}

#[test]
fn explore() {
    let device = Device::flex();
    let ck = checkpoint::load(&checkpoint::bundled_path(), &device, None).unwrap();
    let ds = Dataset::embedded().unwrap();
    let sides = ds.splits();
    let idx: Vec<usize> = (0..ds.samples.len()).filter(|&i| sides[i] == behave::data::windows::SplitSide::Test).collect();
    let feats: Vec<&behave::data::extraction::Features> = idx.iter().map(|&i| &ds.samples[i].features).collect();
    let generated = behave::generate::generate(&ck.generator, &ck.header.model, &feats, &device, |_, _| {});
    for (k, &i) in idx.iter().enumerate() {
        for (name, b) in [("gt", behave::generate::Behaviour::ground_truth(feats[k])), ("gen", generated[k].clone())] {
            let r = b.angles.iter().map(|a| disp(a, Side::Right)).fold(0.0f64, f64::max);
            let l = b.angles.iter().map(|a| disp(a, Side::Left)).fold(0.0f64, f64::max);
            // min left disp among frames where right disp > 0.5*max
            let lmin = b.angles.iter().filter(|a| disp(a, Side::Right) > 0.8 * r).map(|a| disp(a, Side::Left)).fold(9.0f64, f64::min);
            eprintln!("EMB {} {name}: right max {r:.2} left max {l:.2} left when right>0.8max {lmin:.2}", ds.samples[i].id);
        }
    }
    let targets = behave::handshake::grid(5, 5);
    let users = behave::handshake::samples(&targets, 1, 1).unwrap();
    let refs: Vec<_> = users.iter().map(|u| &u.features).collect();
    let learned = behave::generate::generate(&ck.generator, &ck.header.model, &refs, &device, |_, _| {});
    for (k, u) in users.iter().enumerate() {
        let f = behave::handshake::handshake_frame(&u.hands, &targets[k]).unwrap();
        let a = &learned[k].angles[f];
        eprintln!("SWEEP {:5.2} {:4.2}: right {:.2} left {:.2}", targets[k].right_m, targets[k].height_m, disp(a, Side::Right), disp(a, Side::Left));
    }
}
