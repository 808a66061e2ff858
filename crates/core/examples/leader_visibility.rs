//! Diagnostic: is the what-if leader among the first follower's a2a neighbours (nearest 8
//! simulated agents within 60 m, by centre distance) at the current step?
use stopgo_core::whatif::{WhatifConfig, select_scenes};
fn main() {
    let files: Vec<String> = std::env::args().skip(1).collect();
    let cfg = WhatifConfig {
        scenarios: 200,
        ..WhatifConfig::default()
    };
    let all = files
        .iter()
        .flat_map(|f| stopgo_core::io::read_scenarios(std::path::Path::new(f)).unwrap());
    let sel = select_scenes(all.map(Ok), &cfg).unwrap();
    let (mut visible, mut n, mut ranks) = (0, 0, Vec::new());
    for s in &sel.scenes {
        let sc = &s.scenario;
        let now = sc.current_index;
        let f = s.platoon.follower_tracks[0];
        let pf = sc.tracks[f].states[now].center;
        let pl = sc.tracks[s.platoon.leader_track].states[now].center;
        let dl = (pl - pf).truncate().length();
        let mut closer = 0;
        for a in sc.sim_agent_indices() {
            if a == f || a == s.platoon.leader_track {
                continue;
            }
            let p = sc.tracks[a].states[now].center;
            if (p - pf).truncate().length() < dl {
                closer += 1;
            }
        }
        n += 1;
        ranks.push(closer + 1);
        if closer < 8 && dl < 60.0 {
            visible += 1;
        }
    }
    ranks.sort();
    println!(
        "{visible} of {n} first followers have the leader among their 8 nearest within 60 m; leader rank p10/p50/p90 {:?}",
        [ranks[n / 10], ranks[n / 2], ranks[9 * n / 10]]
    );
    for k in [8, 12, 16, 24] {
        println!(
            "K {k}: {} of {n}",
            ranks.iter().filter(|&&r| r <= k).count()
        );
    }
}
