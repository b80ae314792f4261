//! The reference kernel that `bench/compare.py` times beside the ring
//! benchmark (`examples/ring_floor.rs`) computes the simulator's run.

#[allow(dead_code)]
#[path = "../examples/ring_floor.rs"]
mod ring_floor;

#[test]
fn floor_kernel_ends_where_the_simulator_ends_and_its_formation_term_matters() {
    for (n, k, stats, threads) in [(1000, 2, false, 1), (1000, 3, true, 2), (808, 1, false, 3)] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (same, without) = pool.install(|| ring_floor::check(n, k, 60, stats, threads));
        assert!(same <= 1e-9, "N {n}, k {k}: {same:e} m from the simulator");
        assert!(
            without >= 1e-3,
            "N {n}, k {k}: only {without:e} m without the formation term"
        );
    }
}
