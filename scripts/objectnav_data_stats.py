"""ObjectNav on the procedural houses: how the success distance was fitted, the episodes, the detector.

Prints, for object search's default houses (``ObjectNavConfig().world``): the graph's edge
lengths; the share of objects seen from some viewpoint within d metres (line of sight) for several
d; the default episodes per split with their start distances and the skipped (house, category)
pairs; and the noisy detector's recall, precision and false-positive views against the ground truth.

    OMP_NUM_THREADS=1 python scripts/objectnav_data_stats.py
"""

from __future__ import annotations

import numpy as np

from langnav.features.procedural import ProceduralFeatures
from langnav.tasks.objectnav.search.detector import DetectorConfig, noisy_detections, true_detections
from langnav.tasks.objectnav.search.data import build_episodes
from langnav.tasks.objectnav.search.config import ObjectNavConfig
from langnav.world.config import synth_config
from langnav.world.houses.perception import view_boxes
from langnav.world.houses.synth import build_houses


def main() -> int:
    synth = build_houses(synth_config(ObjectNavConfig().world))
    edges, nearest = [], []
    for h in synth.houses:
        sc = h.scan
        edges += [float(np.linalg.norm(sc.positions[u] - sc.positions[v])) for u, v in sc.edges]
        b = view_boxes(h)
        best = np.full(len(h.objects), np.inf)
        np.minimum.at(best, b.objects, b.distance)
        nearest.append(best)
    edges_a, near = np.array(edges), np.concatenate(nearest)
    print(f"{len(synth.houses)} houses: edge length median {np.median(edges_a):.2f} m, 90th percentile {np.percentile(edges_a, 90):.2f} m")
    print(f"{len(near)} objects; seen from some viewpoint within d: " + ", ".join(f"{d:g} m {np.mean(near <= d):.3f}" for d in (1.0, 1.5, 2.0, 2.5, 3.0)))
    data = build_episodes(synth)
    for split, eps in data.episodes.items():
        d = np.array([e.start_dts_m for e in eps])
        print(f"{split}: {len(eps)} episodes in {len(data.split_houses[split])} houses, start distance to success mean {d.mean():.2f} m (min {d.min():.2f}, max {d.max():.2f}), {len({e.category for e in eps})} categories")
    print(f"(house, category) pairs skipped (no reachable success viewpoint in range): {data.skipped}")
    store = ProceduralFeatures(synth.houses)
    hit = det = vis = fp_views = views = 0
    for h in synth.houses[:10]:
        truth = true_detections(store.raw(h.name))
        noisy = noisy_detections(h, truth, DetectorConfig())
        v, d = truth > 0, noisy > 0
        hit += int((v & d).sum())
        det += int(d.sum())
        vis += int(v.sum())
        fp_views += int((d & ~v).any(-1).sum())
        views += v.shape[0] * v.shape[1]
    print(f"noisy detector (10 houses): recall {hit / vis:.3f}, precision {hit / det:.3f}, views with a false detection {fp_views / views:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
