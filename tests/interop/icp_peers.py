"""Open3D's and small_gicp's ICP on the same pairs as register_bench, timed.

Usage: .venv/bin/python tests/interop/icp_peers.py SOURCE.pcd TARGET.pcd MAX_DIST MAX_ITER RUNS
(install: .venv/bin/pip install numpy open3d small_gicp). Both clouds start aligned by
the identity (register_bench moves the source by its initial guess first). Prints one
line per peer and method: `peer method median_ms iterations m00 m01 ... m33` (the 4x4
target_from_source, row-major). Timed: the target's kd-tree and its normals or
covariances (and the source's for GICP), then the registration; reading is not. One
thread: run with OMP_NUM_THREADS=1 (register_bench does), num_threads=1 for
small_gicp. Neighbours: 20 for normals and covariances. Exits 2 when a package does
not import.
"""
import statistics
import sys
import time

try:
    import numpy as np
    import open3d as o3d
    import small_gicp
except ImportError:
    sys.exit(2)

NEIGHBOURS = 20


def timed(runs, f):
    times, out = [], None
    for _ in range(runs):
        t = time.perf_counter()
        out = f()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times), out


def line(peer, method, ms, iterations, m):
    values = " ".join(repr(float(v)) for v in np.asarray(m).reshape(-1))
    print(f"{peer} {method} {ms:.3f} {iterations} {values}", flush=True)


def main():
    src_path, tgt_path = sys.argv[1], sys.argv[2]
    max_dist, max_iter, runs = float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    src = o3d.io.read_point_cloud(src_path)
    tgt = o3d.io.read_point_cloud(tgt_path)
    criteria = o3d.pipelines.registration.ICPConvergenceCriteria(
        relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=max_iter
    )
    reg = o3d.pipelines.registration

    def o3d_p2p():
        return reg.registration_icp(
            src, tgt, max_dist, np.eye(4), reg.TransformationEstimationPointToPoint(), criteria
        )

    def o3d_p2l():
        t = o3d.geometry.PointCloud(tgt.points)
        t.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(NEIGHBOURS))
        return reg.registration_icp(
            src, t, max_dist, np.eye(4), reg.TransformationEstimationPointToPlane(), criteria
        )

    def o3d_gicp():
        s = o3d.geometry.PointCloud(src.points)
        t = o3d.geometry.PointCloud(tgt.points)
        s.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(NEIGHBOURS))
        t.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(NEIGHBOURS))
        return reg.registration_generalized_icp(
            s, t, max_dist, np.eye(4), reg.TransformationEstimationForGeneralizedICP(), criteria
        )

    for method, f in [("point_to_point", o3d_p2p), ("point_to_plane", o3d_p2l), ("gicp", o3d_gicp)]:
        ms, r = timed(runs, f)
        # Open3D does not report its iteration count.
        line("open3d", method, ms, -1, r.transformation)

    s_np = np.asarray(src.points, dtype=np.float64)
    t_np = np.asarray(tgt.points, dtype=np.float64)

    def sg(kind):
        def run():
            target = small_gicp.PointCloud(t_np)
            source = small_gicp.PointCloud(s_np)
            tree = small_gicp.KdTree(target, num_threads=1)
            if kind == "PLANE_ICP":
                small_gicp.estimate_normals(target, tree, num_neighbors=NEIGHBOURS, num_threads=1)
            elif kind == "GICP":
                small_gicp.estimate_covariances(target, tree, num_neighbors=NEIGHBOURS, num_threads=1)
                small_gicp.estimate_covariances(source, num_neighbors=NEIGHBOURS, num_threads=1)
            return small_gicp.align(
                target,
                source,
                tree,
                np.eye(4),
                registration_type=kind,
                max_correspondence_distance=max_dist,
                num_threads=1,
                max_iterations=max_iter,
                rotation_epsilon=1e-6,
                translation_epsilon=1e-6,
            )

        return run

    for method, kind in [("point_to_point", "ICP"), ("point_to_plane", "PLANE_ICP"), ("gicp", "GICP")]:
        ms, r = timed(runs, sg(kind))
        line("small_gicp", method, ms, r.iterations, r.T_target_source)


if __name__ == "__main__":
    main()
