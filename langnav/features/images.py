"""Image features from real views: each viewpoint's 36 discretised views encoded by a CNN into a
(36, D) array, written in the layouts the feature stores read (:mod:`langnav.features.tsv`,
:mod:`langnav.features.hdf5`) — what ``langnav data features`` does.

A views folder holds one folder per scan and in it one folder per viewpoint with the images
``0.jpg`` … ``35.jpg`` (or ``.png``), view ``i`` as the Matterport3D simulator numbers them
(:mod:`langnav.world.geometry`: 12 headings 30° apart at elevation −30°, then 0°, then +30°)::

    VIEWS/17DRP5sb8fy/10c252c90fa24ef3b698c6f54d984c5c_rgb/0.jpg … 35.jpg

A viewpoint folder named ``<viewpoint>_rgb`` is that viewpoint's colour views; where a scan has
such folders its other folders are ignored (the published renderings keep each view's semantic
segmentation beside them, in ``<viewpoint>/``). Each image is resized to ``height`` rows (its width
by its aspect ratio) and encoded by EfficientNet-Lite0 (:mod:`langnav.features.efficientnet_lite`)
into its pooled 1280-d feature.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from langnav.errors import DataError
from langnav.world.geometry import NUM_VIEWS

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
RGB_SUFFIX = "_rgb"


@dataclass(frozen=True)
class ViewFolder:
    """The 36 views of one viewpoint."""

    scan: str
    viewpoint: str
    files: tuple[Path, ...]
    """View i's image file at index i."""


def find_view_folders(root: str | Path) -> list[ViewFolder]:
    """Every viewpoint folder under ``root`` (sorted by scan and viewpoint), each with its 36
    images; a folder that lacks one is a :class:`DataError` naming it and the missing views."""
    root = Path(root)
    if not root.is_dir():
        raise DataError("not a folder of views (one folder per scan, in it one per viewpoint)", file=root)
    out: list[ViewFolder] = []
    for scan_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        folders = sorted(p for p in scan_dir.iterdir() if p.is_dir())
        rgb = [p for p in folders if p.name.endswith(RGB_SUFFIX)]
        for folder in rgb or folders:
            viewpoint = folder.name[: -len(RGB_SUFFIX)] if rgb else folder.name
            out.append(ViewFolder(scan_dir.name, viewpoint, _view_files(folder)))
    if not out:
        raise DataError("holds no viewpoint folders (expected SCAN/VIEWPOINT/0.jpg … 35.jpg)", file=root)
    return out


def _view_files(folder: Path) -> tuple[Path, ...]:
    by_index: dict[int, Path] = {}
    for p in folder.iterdir():
        if p.suffix.lower() in IMAGE_SUFFIXES and p.stem.isdigit():
            if int(p.stem) in by_index:
                raise DataError(f"two images of view {int(p.stem)} ({by_index[int(p.stem)].name}, {p.name})", file=folder)
            by_index[int(p.stem)] = p
    missing = [i for i in range(NUM_VIEWS) if i not in by_index]
    if missing:
        shown = ", ".join(map(str, missing[:6])) + (" …" if len(missing) > 6 else "")
        raise DataError(f"missing the images of {len(missing)} of the {NUM_VIEWS} views ({shown}; expected 0.jpg … 35.jpg)", file=folder)
    extra = sorted(i for i in by_index if i >= NUM_VIEWS)
    if extra:
        raise DataError(f"has an image of view {extra[0]}, beyond the {NUM_VIEWS} views 0 … 35", file=folder)
    return tuple(by_index[i] for i in range(NUM_VIEWS))


def read_views(views: ViewFolder, height: int) -> tuple[np.ndarray, tuple[int, int]]:
    """(36, height, W, 3) uint8 RGB images of a viewpoint, resized, and the original (width,
    height); an unreadable image or one of another size is a :class:`DataError` naming the file."""
    import cv2

    images, size = [], None
    for path in views.files:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise DataError("cannot read this image (missing, damaged or not an image)", file=path)
        if size is None:
            size = (img.shape[1], img.shape[0])
        elif (img.shape[1], img.shape[0]) != size:
            raise DataError(f"is {img.shape[1]}×{img.shape[0]}, but view 0 of its viewpoint is {size[0]}×{size[1]}", file=path)
        width = max(1, round(size[0] * height / size[1]))
        images.append(cv2.cvtColor(cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB))
    assert size is not None
    return np.stack(images), size


@dataclass
class EncodeStats:
    """What an encoding run did: viewpoints, views, seconds and views per second of the CNN."""

    viewpoints: int = 0
    views: int = 0
    seconds: float = 0.0
    image_size: tuple[int, int] | None = None

    @property
    def views_per_s(self) -> float:
        return self.views / self.seconds if self.seconds else 0.0


def encode_views(folders: list[ViewFolder], *, height: int = 224, batch_size: int = 36, stats: EncodeStats | None = None, progress: bool = True,
                 weights: str | None = None) -> Iterator[tuple[str, str, np.ndarray]]:  # fmt: skip
    """``(scan, viewpoint, features (36, 1280) float32)`` of each folder, in order (a generator:
    the writers consume it row by row). ``stats`` collects the throughput."""
    import torch
    from tqdm import tqdm

    from langnav.features.efficientnet_lite import load_efficientnet_lite0, preprocess

    if batch_size < 1:
        raise ValueError(f"batch size must be positive, not {batch_size}")
    model = load_efficientnet_lite0(weights)
    stats = stats if stats is not None else EncodeStats()
    bar = tqdm(total=len(folders) * NUM_VIEWS, desc="views", unit="view", disable=not progress, dynamic_ncols=True)
    try:
        for views in folders:
            images, size = read_views(views, height)
            stats.image_size = stats.image_size or size
            t0 = time.perf_counter()
            with torch.inference_mode():
                feats = torch.cat([model.features(preprocess(images[i : i + batch_size])) for i in range(0, NUM_VIEWS, batch_size)])
            stats.seconds += time.perf_counter() - t0
            stats.viewpoints += 1
            stats.views += NUM_VIEWS
            bar.update(NUM_VIEWS)
            bar.set_postfix(views_per_s=f"{stats.views_per_s:.1f}")
            yield views.scan, views.viewpoint, feats.numpy().astype(np.float32)
    finally:
        bar.close()
