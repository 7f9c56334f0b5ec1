"""The planner's disk caches give exactly what a fresh computation gives: the object regions' intersection graph
and the base free-space raster."""

from __future__ import annotations

import numpy as np

from cograsp.runtime.scene.tasks import load_task


def box_region(c, half=0.4):
    """A box region (A, b) in (x, y, yaw) centred at ``c``."""
    c = np.asarray(c, dtype=float)
    return np.vstack([np.eye(3), -np.eye(3)]), np.concatenate([c + half, -(c - half)])


def test_region_graph_from_disk_equals_the_recomputed_one(tmp_path, monkeypatch):
    monkeypatch.setenv("COGRASP_CACHE", str(tmp_path))
    from pydrake.geometry.optimization import HPolyhedron

    from cograsp.runtime.planning.regions import RegionLibrary, RegionSet

    rng = np.random.default_rng(0)
    A, b = [], []
    for c in rng.uniform(0, 2, size=(6, 3)):  # boxes in (x, y, yaw), some overlapping
        A.append(np.vstack([np.eye(3), -np.eye(3)]))
        b.append(np.concatenate([c + 0.4, -(c - 0.4)]))
    path = tmp_path / "lib.npz"
    lib = RegionLibrary(RegionSet((), (), np.zeros((0, 3))), yaw_axis=2, path=path)
    for Ak, bk, seed in zip(A, b, rng.uniform(size=(6, 3))):
        lib.add(Ak, bk, seed)
    graph = path.with_name("lib-graph.npy")
    assert graph.is_file()
    again = RegionLibrary(RegionSet((), (), np.zeros((0, 3))), yaw_axis=2, path=path)  # from the saved graph
    np.testing.assert_array_equal(again._adj, lib._adj)
    graph.unlink()
    fresh = RegionLibrary(RegionSet((), (), np.zeros((0, 3))), yaw_axis=2, path=path)  # recomputed
    np.testing.assert_array_equal(fresh._adj, lib._adj)
    assert lib._adj.shape == (18, 18) and lib._adj.any(axis=1).all()
    np.save(graph, np.zeros((5, 5), dtype=bool))  # a graph of another region set is ignored
    stale = RegionLibrary(RegionSet((), (), np.zeros((0, 3))), yaw_axis=2, path=path)
    np.testing.assert_array_equal(stale._adj, lib._adj)
    # the box test in front of the LP drops no edge: against one LP per pair of stored copies, also for a region
    # added to a library whose graph came from the cache (its boxes computed then)
    again.add(*box_region([1.0, 1.0, 2 * np.pi - 0.2]), np.zeros(3))
    for library in (lib, again):
        n = len(library._A)
        brute = np.array([[not HPolyhedron(library._A[a], library._b[a]).Intersection(
            HPolyhedron(library._A[c], library._b[c])).IsEmpty() for c in range(n)] for a in range(n)])
        np.testing.assert_array_equal(library._adj, brute)


def test_libraries_of_two_processes_share_their_regions_through_the_file(tmp_path):
    """Two libraries on one file (as in two workers): each takes in what the other saved, a save merges rather
    than overwrites, and the intersection graph of the merged library equals a recomputed one."""
    from cograsp.runtime.planning.regions import RegionLibrary, RegionSet

    empty = RegionSet((), (), np.zeros((0, 3)))
    path = tmp_path / "shared.npz"
    first, second = (RegionLibrary(empty, yaw_axis=2, path=path) for _ in range(2))
    first.add(*box_region([0.0, 0.0, 0.0]), np.zeros(3))
    assert second.refresh() == 1 and second.refresh() == 0
    assert second.contains(np.array([[0.1, 0.1, 0.1]])).any()
    first.add(*box_region([0.5, 0.0, 0.0]), np.full(3, 0.5))
    second.add(*box_region([5.0, 5.0, 0.0]), np.full(3, 5.0))     # merges the region first saved since its refresh
    assert len(second.base) == 3
    assert len(RegionSet.load(path)) == 3
    assert first.refresh() == 1 and len(first.base) == 3
    path.with_name("shared-graph.npy").unlink()
    fresh = RegionLibrary(empty, yaw_axis=2, path=path)             # its graph recomputed
    fresh_graph = {(tuple(fresh._b[a]), tuple(fresh._b[c])) for a, c in zip(*np.nonzero(fresh._adj))}
    for lib in (first, second):
        graph = {(tuple(lib._b[a]), tuple(lib._b[c])) for a, c in zip(*np.nonzero(lib._adj))}
        assert graph == fresh_graph


def test_base_free_raster_from_disk_equals_the_geometry(tmp_path, monkeypatch):
    monkeypatch.setenv("COGRASP_CACHE", str(tmp_path))
    from cograsp.runtime.planning import fields

    scene = load_task("configs/tasks/default.yaml").situation.scene
    fields._BASE_FREE.clear()
    free, origin = fields._base_free(scene, 0.05)
    assert list((tmp_path / "fields").glob("basefree-*.npz"))
    fields._BASE_FREE.clear()
    again, _ = fields._base_free(scene, 0.05)  # from disk
    np.testing.assert_array_equal(again, free)
    centers, _ = fields._grid(scene.lower, scene.upper, 0.05)
    from cograsp.runtime.scene.world import scene_geometry

    truth = scene_geometry(scene).base_free(centers.reshape(-1, 2)).reshape(centers.shape[:2])
    np.testing.assert_array_equal(free, truth)
    assert 0 < free.mean() < 1


def test_a_truncated_base_region_cache_is_rebuilt_with_a_warning(tmp_path, monkeypatch, caplog):
    """A cache cut short (a full disk, a killed writer) gave BadZipFile on every run; now it is rebuilt and healed."""
    monkeypatch.setenv("COGRASP_CACHE", str(tmp_path))
    from cograsp.runtime.planning import regions as R

    scene = load_task("configs/tasks/default.yaml").situation.scene
    built = R.RegionSet(*(tuple(x) for x in zip(box_region([1.0, 1.0, 0.0]), box_region([2.0, 1.0, 0.0]))),
                        np.array([[1.0, 1.0, 0.0], [2.0, 1.0, 0.0]]))
    calls = []
    monkeypatch.setattr(R.BaseRegionBuilder, "cover", lambda self: calls.append(1) or built)
    path = R.cache_dir() / f"{R.base_region_key(scene)}.npz"
    R.base_regions(scene)
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    with caplog.at_level("WARNING", logger=R.__name__):
        again = R.base_regions(scene)
    assert len(calls) == 2 and len(again) == 2
    assert any("damaged region cache" in r.getMessage() and str(path) in r.getMessage() for r in caplog.records)
    assert path.read_bytes() == good, "the rebuilt regions replaced the damaged file"
    assert len(R.base_regions(scene)) == 2 and len(calls) == 2, "and the next run reads it"


def test_a_damaged_region_library_starts_again_and_is_overwritten(tmp_path, caplog):
    from cograsp.runtime.planning.regions import DamagedCache, RegionLibrary, RegionSet

    empty = RegionSet((), (), np.zeros((0, 3)))
    path = tmp_path / "lib.npz"
    RegionLibrary(empty, yaw_axis=2, path=path).add(*box_region([0.0, 0.0, 0.0]), np.zeros(3))
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 3: len(raw) // 3 + 4] = b"\xde\xad\xbe\xef"   # four bytes flipped inside a member
    path.write_bytes(bytes(raw))
    try:
        RegionSet.load(path)
    except DamagedCache as exc:
        assert str(path) in str(exc)
    else:
        raise AssertionError("a flipped cache loaded")
    with caplog.at_level("WARNING"):
        lib = RegionLibrary(empty, yaw_axis=2, path=path)
    assert len(lib.base) == 0 and any("damaged region cache" in r.getMessage() for r in caplog.records)
    lib.add(*box_region([1.0, 0.0, 0.0]), np.ones(3))
    assert len(RegionSet.load(path)) == 1
