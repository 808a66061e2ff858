//! Displacement errors (docs/wosac.md §4.10, §7): ADE per rollout and evaluated object, and minADE
//! over whole joint rollouts. Not part of the meta-metric.

use super::scene::SceneTensors;

/// ADE of each evaluated object in one simulated scene against the log: 3D error summed over
/// the log-valid steps, divided by the number of log-valid steps over **all** steps (history
/// included, where the error is 0), as the reference does.
pub fn average_displacement_errors(sim: &SceneTensors, log: &SceneTensors) -> Vec<f32> {
    (0..log.n_eval)
        .map(|o| {
            let (mut sum, mut n) = (0.0f32, 0u32);
            for t in 0..log.n_steps {
                let i = log.at(o, t);
                if !log.valid[i] {
                    continue;
                }
                let (dx, dy, dz) = (
                    sim.x[i] - log.x[i],
                    sim.y[i] - log.y[i],
                    sim.z[i] - log.z[i],
                );
                sum += (dx * dx + dy * dy + dz * dz).sqrt();
                n += 1;
            }
            sum / n as f32
        })
        .collect()
}

/// `(mean ADE over all rollouts and objects, min over rollouts of the per-rollout mean)` from
/// per-rollout ADE rows.
pub fn ade_and_min_ade(per_rollout: &[Vec<f32>]) -> (f32, f32) {
    let (mut total, mut count) = (0.0f64, 0usize);
    let mut min = f32::INFINITY;
    for row in per_rollout {
        let s: f64 = row.iter().map(|v| *v as f64).sum();
        total += s;
        count += row.len();
        min = min.min((s / row.len() as f64) as f32);
    }
    ((total / count as f64) as f32, min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::ObjectType;

    #[test]
    fn denominator_counts_history_steps() {
        // 4 steps, current index 1: history steps 0, 1; future 2, 3 with errors 3 and 5 (3-4-5).
        let log = SceneTensors {
            n_objects: 1,
            n_steps: 4,
            n_eval: 1,
            current_index: 1,
            ids: vec![1],
            object_type: vec![ObjectType::Vehicle],
            x: vec![0.0; 4],
            y: vec![0.0; 4],
            z: vec![0.0; 4],
            heading: vec![0.0; 4],
            valid: vec![true; 4],
            length: vec![4.0],
            width: vec![2.0],
            height: vec![1.5],
        };
        let mut sim = log.clone();
        sim.x[2] = 3.0;
        sim.x[3] = 3.0;
        sim.y[3] = 4.0;
        assert_eq!(average_displacement_errors(&sim, &log), [(3.0 + 5.0) / 4.0]);
        // An invalid logged step drops out of both sums.
        let mut gap = log.clone();
        gap.valid[3] = false;
        assert_eq!(average_displacement_errors(&sim, &gap), [3.0 / 3.0]);
        let (ade, min_ade) = ade_and_min_ade(&[vec![1.0, 3.0], vec![2.0, 0.0]]);
        assert_eq!((ade, min_ade), (1.5, 1.0));
    }
}
