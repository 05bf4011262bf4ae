"""RefCOCO, RefCOCO+ and RefCOCOg in the refer-API layout, read as referring-expression :class:`Scenes`.

The layout is the one of the refer API (lichengunc/refer)::

    <root>/<dataset>/refs(<split_by>).p     e.g. refcoco/refs(unc).p, refcocog/refs(umd).p
    <root>/<dataset>/instances.json

* ``refs(<split_by>).p`` is a pickle (protocol 0-5, Python 2 or 3) of a list of ref dicts with the
  keys ``ref_id``, ``ann_id``, ``image_id``, ``split``, ``category_id``, ``sent_ids`` and
  ``sentences`` (a list of ``{"sent", "raw", "tokens", "sent_id"}``). It is read with a restricted
  unpickler that resolves **no** global at all: plain lists, dicts, tuples, strings, bytes,
  numbers, booleans and ``None`` need none, and a pickle that names any class or function
  (``os.system``, ``numpy.ndarray``, ...) is refused with a :class:`~langnav.errors.DataError`
  naming the file and that global before anything in it runs. Python-2 byte strings are decoded
  as UTF-8 (Latin-1 where they are not valid UTF-8), dict keys included.

  A pickle can reference one list from many places, and nest such lists: a few kilobytes (a "billion
  laughs") then stand for more values than memory holds once the references are expanded, as the
  decoding and every later walk over the refs do. Every value of a pickle costs at least one byte of
  the file unless it is such a reference, and a real refs file holds each ref, sentence and token
  list once (50,000 refs laid out as RefCOCO's, pickled with protocol 0 to 4: 0.11 to 0.19 values per
  byte, repeated tokens shared as Python shares them), so the decoding counts the values
  it visits, every reference expanded, and refuses a file with more than
  ``max(REFS_MIN_VALUES, REFS_VALUES_PER_BYTE * size in bytes)`` (:func:`refs_value_limit`:
  100,000 and 2 per byte) with a :class:`~langnav.errors.DataError` naming the file, before
  anything is built from it.
* ``instances.json`` is COCO-style: ``images`` (``id``, ``width``, ``height``), ``annotations``
  (``id``, ``image_id``, ``category_id``, ``bbox`` = ``[x, y, w, h]`` in pixels) and
  ``categories`` (``id``, ``name``).

**Scenes.** One scene per (ref, sentence), in the refs file's order: the candidates are every
annotation of the ref's image, in the order ``instances.json`` lists them (as the refer API's
``imgToAnns``); the target is the ref's ``ann_id``; the expression is the sentence's ``sent``;
the id is ``"<ref_id>_<sent_id>"``. A candidate's ``location`` is ``[x/W, y/H, (x+w)/W, (y+h)/H,
w*h/(W*H)]`` for its bbox in an image of W x H pixels (a box may overhang the image by up to
:data:`BOX_TOLERANCE` pixels of rounding and is then clipped to it); its ``category`` is the index
of its ``category_id`` among the sorted category ids of ``instances.json``; every scene is of kind
``"sparse"`` (index 0 of :data:`~langnav.tasks.refexp.data.KINDS`). Scenes are padded to the
split's largest candidate count (``mask`` False, ``category`` -1, zero features and locations).

**Visual features** are per annotation id, from one file whose type is recognised by its content:

* **TSV** (UTF-8 text, tab-separated, one line per annotation): ``ann_id<TAB>v1<TAB>v2...<TAB>vD``
  with ``ann_id`` an integer and the values decimal floats. No header is needed; a first line
  whose first field is literally ``ann_id`` is taken as a header and skipped. Blank lines are
  ignored. Every line must have the same number of values.
* **HDF5**, either of

  - *matrix + ids*: root datasets ``ids`` of shape (N,) (integers) and ``features`` of shape (N, D)
    (floats), row i holding the features of annotation ``ids[i]``;
  - *one dataset per annotation*: a root dataset named by the annotation id (``"12345"``) of shape
    (D,) or (1, D), floats.

  The matrix layout is used when the file has both ``ids`` and ``features``; otherwise the
  per-annotation one. Only the rows the loaded splits need are read.

Only the annotations of the images the requested splits refer to are checked and need features.
Every fault — a missing file, an unreadable or unsafe pickle, a ref whose annotation or image is
not in ``instances.json``, an image without annotations, a bbox of non-positive size or outside
its image, a missing feature row, rows of different lengths, a non-finite value, a split the refs
do not hold — raises one :class:`~langnav.errors.DataError` naming the file, the record and the
fault; nothing is returned in part.
"""

from __future__ import annotations

import io
import math
import os
import pickle
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from langnav.errors import DataError, InvalidArgumentError
from langnav.io import read_json
from langnav.tasks.refexp.data import KINDS, LOCATION_DIM, Scenes

SPLITS = ("train", "val", "testA", "testB")
"""The splits of RefCOCO / RefCOCO+ (``unc``); RefCOCOg has ``train``, ``val`` (and ``test`` for ``umd``)."""

BOX_TOLERANCE = 1.0
"""Pixels a bbox may overhang its image (rounding in the annotations) before it is an error."""

TSV_HEADER = "ann_id"
"""First field of an optional header line of a TSV feature file."""

REFS_VALUES_PER_BYTE = 2
"""Values a refs file may hold per byte of its size once shared references are expanded (module docstring)."""

REFS_MIN_VALUES = 100_000
"""Values any refs file may hold once shared references are expanded, however small it is."""

_SPARSE = KINDS.index("sparse")


# ----- the refs pickle -----------------------------------------------------------------------------
class _RefsUnpickler(pickle.Unpickler):
    """An unpickler that resolves no global: builtin containers and scalars only."""

    def __init__(self, file: io.BufferedIOBase, path: Path) -> None:
        super().__init__(file, encoding="bytes")  # Python-2 str -> bytes, decoded by _decode
        self._path = path

    def find_class(self, module: str, name: str) -> Any:
        raise DataError(
            f"refused to unpickle: the pickle asks for the global {module}.{name}; a refs file may hold only "
            "lists, dicts, tuples, strings, bytes, numbers, booleans and None (nothing in it was run)",
            file=self._path,
        )

    def persistent_load(self, pid: Any) -> Any:
        raise DataError("refused to unpickle: the pickle asks for a persistent object", file=self._path)


class _Expanded(Exception):
    """More values than :func:`refs_value_limit` allows once shared references are expanded."""


def refs_value_limit(size_bytes: int) -> int:
    """How many values a refs file of ``size_bytes`` bytes may hold once shared references are
    expanded: ``max(REFS_MIN_VALUES, REFS_VALUES_PER_BYTE * size_bytes)``."""
    return max(REFS_MIN_VALUES, REFS_VALUES_PER_BYTE * size_bytes)


def _decode(obj: Any, limit: int) -> Any:
    """``obj`` with every bytes (Python-2 str) decoded to str, in dict keys too; raises
    :class:`_Expanded` once it has visited more than ``limit`` values (every container, key and
    scalar counts, as often as it is referenced)."""
    left = limit

    def walk(obj: Any) -> Any:
        nonlocal left
        left -= 1
        if left < 0:
            raise _Expanded
        if isinstance(obj, bytes):
            try:
                return obj.decode("utf-8")
            except UnicodeDecodeError:
                return obj.decode("latin-1")
        if isinstance(obj, dict):
            return {walk(k): walk(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [walk(v) for v in obj]
        if isinstance(obj, tuple):
            return tuple(walk(v) for v in obj)
        return obj

    return walk(obj)


def read_refs(path: str | PathLike[str]) -> list[dict]:
    """The refs of a ``refs(<split_by>).p`` file as plain dicts (see the module docstring)."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            limit = refs_value_limit(size)
            data = _RefsUnpickler(handle, path).load()
    except DataError:
        raise
    except OSError as err:
        raise DataError(f"cannot read refs file ({err.strerror or err})", file=path) from None
    except RecursionError:
        raise DataError("not a readable pickle (nested too deeply)", file=path) from None
    except Exception as err:  # UnpicklingError, EOFError, ValueError, ... from a corrupt stream
        raise DataError(f"not a readable pickle ({type(err).__name__}: {err})", file=path) from None
    try:
        data = _decode(data, limit)
    except RecursionError:
        raise DataError("refs nested too deeply", file=path) from None
    except _Expanded:
        raise DataError(
            f"more than {limit:,} values once shared references are expanded (the limit for a file of {size:,} bytes: "
            f"{REFS_VALUES_PER_BYTE} per byte, at least {REFS_MIN_VALUES:,}); a real refs file holds each ref, sentence and list once",
            file=path,
        ) from None
    if not isinstance(data, list):
        raise DataError(f"expected a list of ref dicts, found {type(data).__name__}", file=path)
    return data


# ----- instances.json ------------------------------------------------------------------------------
def _int(value: Any, file: Path, record: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise DataError(f"{key} must be an integer, found {value!r}", file=file, record=record)
    return value


def _number(value: Any, file: Path, record: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DataError(f"{key} must be a finite number, found {value!r}", file=file, record=record)
    return float(value)


def _field(entry: Any, key: str, file: Path, record: str) -> Any:
    if not isinstance(entry, dict):
        raise DataError(f"expected a dict (an object), found {type(entry).__name__}", file=file, record=record)
    if key not in entry:
        raise DataError(f"no {key!r} field", file=file, record=record)
    return entry[key]


class _Instances:
    """The parts of a COCO instances file the loader needs, indexed by id."""

    def __init__(self, path: Path) -> None:
        self.path = path
        data = read_json(path, "COCO instances", dict)
        for key in ("images", "annotations", "categories"):
            if not isinstance(data.get(key), list):
                raise DataError(f"expected a list under {key!r} (COCO instances layout)", file=path)
        self.size: dict[int, tuple[float, float]] = {}
        for i, img in enumerate(data["images"]):
            record = f"images[{i}]"
            iid = _int(_field(img, "id", path, record), path, record, "id")
            record = f"image {iid}"
            if iid in self.size:
                raise DataError("duplicate image id", file=path, record=record)
            w = _number(_field(img, "width", path, record), path, record, "width")
            h = _number(_field(img, "height", path, record), path, record, "height")
            if w <= 0 or h <= 0:
                raise DataError(f"image size {w:g} x {h:g} is not positive", file=path, record=record)
            self.size[iid] = (w, h)
        cat_ids = set()
        for i, cat in enumerate(data["categories"]):
            record = f"categories[{i}]"
            cid = _int(_field(cat, "id", path, record), path, record, "id")
            if cid in cat_ids:
                raise DataError("duplicate category id", file=path, record=f"category {cid}")
            cat_ids.add(cid)
        self.category_ids = sorted(cat_ids)
        index = {c: k for k, c in enumerate(self.category_ids)}
        self.image_of: dict[int, int] = {}
        self.category: dict[int, int] = {}
        self.bbox: dict[int, Any] = {}
        self.anns_of: dict[int, list[int]] = {}
        for i, ann in enumerate(data["annotations"]):
            record = f"annotations[{i}]"
            aid = _int(_field(ann, "id", path, record), path, record, "id")
            record = f"annotation {aid}"
            if aid in self.image_of:
                raise DataError("duplicate annotation id", file=path, record=record)
            iid = _int(_field(ann, "image_id", path, record), path, record, "image_id")
            cid = _int(_field(ann, "category_id", path, record), path, record, "category_id")
            if cid not in index:
                raise DataError(f"category_id {cid} is not among the file's categories", file=path, record=record)
            self.image_of[aid] = iid
            self.category[aid] = index[cid]
            self.bbox[aid] = _field(ann, "bbox", path, record)  # checked when the annotation is used
            self.anns_of.setdefault(iid, []).append(aid)

    def location(self, aid: int) -> np.ndarray:
        """The 5-d location of annotation ``aid`` in its image (bbox checked here)."""
        record = f"annotation {aid} (image {self.image_of[aid]})"
        box = self.bbox[aid]
        if not isinstance(box, (list, tuple)) or len(box) != 4:
            raise DataError(f"bbox must be [x, y, w, h], found {box!r}", file=self.path, record=record)
        x, y, w, h = (_number(v, self.path, record, "bbox") for v in box)
        W, H = self.size[self.image_of[aid]]
        if w <= 0 or h <= 0:
            raise DataError(f"bbox {list(box)} has non-positive size {w:g} x {h:g}", file=self.path, record=record)
        t = BOX_TOLERANCE
        if x < -t or y < -t or x + w > W + t or y + h > H + t:
            raise DataError(
                f"bbox {list(box)} (x1, y1, x2, y2 = {x:g}, {y:g}, {x + w:g}, {y + h:g}) lies outside the {W:g} x {H:g} image",
                file=self.path,
                record=record,
            )
        x1, y1, x2, y2 = max(x, 0.0), max(y, 0.0), min(x + w, W), min(y + h, H)
        return np.array([x1 / W, y1 / H, x2 / W, y2 / H, (x2 - x1) * (y2 - y1) / (W * H)], np.float64)


# ----- feature files -------------------------------------------------------------------------------
def read_features(path: str | PathLike[str], ann_ids: Sequence[int]) -> dict[int, np.ndarray]:
    """Float32 feature vectors of the annotations ``ann_ids`` from a TSV or HDF5 feature file
    (layouts in the module docstring); every id must have a row, of one common length, finite."""
    path = Path(path)
    want = sorted(set(int(a) for a in ann_ids))
    if not path.is_file():
        raise DataError("feature file does not exist", file=path)
    out = _read_hdf5(path, want) if h5py.is_hdf5(path) else _read_tsv(path, want)
    missing = [a for a in want if a not in out]
    if missing:
        raise DataError(
            f"no feature row for annotation id {missing[0]} ({len(missing)} of {len(want)} candidate annotations missing)",
            file=path,
            record=f"ann_id {missing[0]}",
        )
    for aid in want:
        if not np.isfinite(out[aid]).all():
            raise DataError(
                f"non-finite feature value (NaN or infinity, at index {int(np.argmax(~np.isfinite(out[aid])))})",
                file=path,
                record=f"ann_id {aid}",
            )
    return out


def _read_tsv(path: Path, want: list[int]) -> dict[int, np.ndarray]:
    wanted = set(want)
    out: dict[int, np.ndarray] = {}
    seen: dict[int, int] = {}
    width: tuple[int, int] | None = None  # (values per line, first line)
    try:
        with open(path, encoding="utf-8", newline="") as handle:
            line_no = 0
            try:
                for line_no, line in enumerate(handle, start=1):
                    line = line.rstrip("\r\n")
                    if not line.strip():
                        continue
                    fields = line.split("\t")
                    if line_no == 1 and fields[0].strip() == TSV_HEADER:
                        continue
                    record = f"line {line_no}"
                    try:
                        aid = int(fields[0])
                    except ValueError:
                        raise DataError(
                            f"first column must be an integer annotation id, found {fields[0][:40]!r} "
                            "(layout: ann_id<TAB>v1<TAB>...<TAB>vD per line)",
                            file=path,
                            record=record,
                        ) from None
                    n = len(fields) - 1
                    if n == 0:
                        raise DataError(f"annotation {aid} has no feature values", file=path, record=record)
                    if width is None:
                        width = (n, line_no)
                    elif n != width[0]:
                        raise DataError(
                            f"annotation {aid} has {n} feature values, line {width[1]} has {width[0]} (rows of different lengths)",
                            file=path,
                            record=record,
                        )
                    if aid in seen:
                        raise DataError(f"duplicate row for annotation {aid} (first on line {seen[aid]})", file=path, record=record)
                    seen[aid] = line_no
                    if aid in wanted:
                        try:
                            vec = np.array([float(v) for v in fields[1:]], np.float64)
                        except ValueError as err:
                            raise DataError(f"annotation {aid}: feature value is not a number ({err})", file=path, record=record) from None
                        out[aid] = vec.astype(np.float32)
            except UnicodeDecodeError:
                raise DataError("neither an HDF5 file nor UTF-8 TSV text", file=path, record=f"line {line_no + 1}") from None
    except OSError as err:
        raise DataError(f"cannot read feature file ({err.strerror or err})", file=path) from None
    if width is None:
        raise DataError("feature file has no rows", file=path)
    return out


def _read_hdf5(path: Path, want: list[int]) -> dict[int, np.ndarray]:
    out: dict[int, np.ndarray] = {}
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise DataError(f"not a readable HDF5 file ({err})", file=path) from None
    with f:
        if "ids" in f and "features" in f:
            ids_ds, feats_ds = f["ids"], f["features"]
            if not isinstance(ids_ds, h5py.Dataset) or ids_ds.ndim != 1 or not np.issubdtype(ids_ds.dtype, np.integer):
                raise DataError("'ids' must be a 1-d integer dataset (matrix + ids layout)", file=path, record="dataset ids")
            if not isinstance(feats_ds, h5py.Dataset) or feats_ds.ndim != 2 or feats_ds.shape[0] != ids_ds.shape[0] or feats_ds.shape[1] == 0:
                shape = getattr(feats_ds, "shape", None)
                raise DataError(f"'features' has shape {shape}, expected ({ids_ds.shape[0]}, D) to match 'ids'", file=path, record="dataset features")
            if not np.issubdtype(feats_ds.dtype, np.floating):
                raise DataError(f"dtype {feats_ds.dtype} is not a float type", file=path, record="dataset features")
            ids = np.asarray(ids_ds[()], np.int64)
            uniq, counts = np.unique(ids, return_counts=True)
            if (counts > 1).any():
                raise DataError(f"annotation id {int(uniq[np.argmax(counts > 1)])} appears twice in 'ids'", file=path, record="dataset ids")
            row = {int(a): i for i, a in enumerate(ids)}
            take = sorted(row[a] for a in want if a in row)
            if take:
                block = np.asarray(feats_ds[take], np.float32)
                for k, r in enumerate(take):
                    out[int(ids[r])] = block[k]
            return out
        dim: tuple[int, str] | None = None
        for aid in want:
            key = str(aid)
            ds = f.get(key)
            if ds is None:
                continue
            record = f"dataset {key}"
            if not isinstance(ds, h5py.Dataset):
                raise DataError("expected a dataset, found a group", file=path, record=record)
            shape = ds.shape
            if shape is None or not (len(shape) == 1 or (len(shape) == 2 and shape[0] == 1)) or shape[-1] == 0:
                raise DataError(f"shape {shape}, expected (D,) or (1, D)", file=path, record=record)
            if not np.issubdtype(ds.dtype, np.floating):
                raise DataError(f"dtype {ds.dtype} is not a float type", file=path, record=record)
            if dim is None:
                dim = (shape[-1], key)
            elif shape[-1] != dim[0]:
                raise DataError(
                    f"annotation {aid} has {shape[-1]} feature values, dataset {dim[1]} has {dim[0]} (rows of different lengths)",
                    file=path,
                    record=record,
                )
            out[aid] = np.asarray(ds[()], np.float32).reshape(-1)
    return out


# ----- the loader ----------------------------------------------------------------------------------
def _check_layout(root: Path, dataset: str, split_by: str, features: Path) -> tuple[Path, Path]:
    folder = root / dataset
    refs, instances = folder / f"refs({split_by}).p", folder / "instances.json"
    missing = [p for p in (refs, instances) if not p.is_file()]
    if missing:
        hint = ""
        if folder.is_dir():
            others = sorted(p.name for p in folder.glob("refs(*).p"))
            hint = f"; {folder} holds {', '.join(others) if others else 'no refs(*).p file'}"
        elif root.is_dir():
            hint = f"; {root} has no {dataset}/ folder"
        else:
            hint = f"; {root} is not a folder"
        also = f" (and {missing[1]} is missing too)" if len(missing) > 1 else ""
        raise DataError(
            f"missing{also}; the refer layout is <root>/<dataset>/refs(<split_by>).p "
            f"and <root>/<dataset>/instances.json{hint}",
            file=missing[0],
        )
    if not features.is_file():
        raise DataError("feature file does not exist (TSV or HDF5 features per annotation id)", file=features)
    return refs, instances


def _scene_rows(refs: list, refs_path: Path, inst: _Instances, splits: Sequence[str]) -> dict[str, list[tuple]]:
    """Per split, the rows (id, expression, candidate ann ids, target position) in file order."""
    rows: dict[str, list[tuple]] = {s: [] for s in splits}
    for i, ref in enumerate(refs):
        record = f"refs[{i}]"
        split = _field(ref, "split", refs_path, record)
        if split not in rows:
            continue
        ref_id = _int(_field(ref, "ref_id", refs_path, record), refs_path, record, "ref_id")
        record = f"ref_id {ref_id}"
        aid = _int(_field(ref, "ann_id", refs_path, record), refs_path, record, "ann_id")
        iid = _int(_field(ref, "image_id", refs_path, record), refs_path, record, "image_id")
        sentences = _field(ref, "sentences", refs_path, record)
        if iid not in inst.size:
            raise DataError(f"image_id {iid} is not among the images of {inst.path}", file=refs_path, record=record)
        cands = inst.anns_of.get(iid)
        if not cands:
            raise DataError(f"image {iid} has no annotations in {inst.path}", file=refs_path, record=record)
        if aid not in inst.image_of:
            raise DataError(f"ann_id {aid} is not among the annotations of {inst.path}", file=refs_path, record=record)
        if inst.image_of[aid] != iid:
            raise DataError(f"ann_id {aid} belongs to image {inst.image_of[aid]} in {inst.path}, not to image {iid}", file=refs_path, record=record)
        if not isinstance(sentences, list) or not sentences:
            raise DataError("sentences must be a non-empty list", file=refs_path, record=record)
        target = cands.index(aid)
        for k, sent in enumerate(sentences):
            srec = f"{record} sentences[{k}]"
            text = _field(sent, "sent", refs_path, srec)
            if not isinstance(text, str):
                raise DataError(f"sent must be a string, found {type(text).__name__}", file=refs_path, record=srec)
            sid = _int(_field(sent, "sent_id", refs_path, srec), refs_path, srec, "sent_id")
            rows[split].append((f"{ref_id}_{sid}", text, cands, target))
    return rows


def load_refcoco(
    root: str | PathLike[str],
    dataset: str = "refcoco",
    split_by: str = "unc",
    *,
    features: str | PathLike[str],
    splits: Sequence[str] = SPLITS,
) -> dict[str, Scenes]:
    """The scenes of ``splits`` of ``<root>/<dataset>/refs(<split_by>).p``, with candidate features
    from ``features`` (layouts in the module docstring), as ``{split: Scenes}`` in ``splits`` order.

    Every requested split must be present in the refs file (the error lists the ones it holds;
    RefCOCOg has no ``testA`` / ``testB``, so pass ``splits=("train", "val")`` or ``("train",
    "val", "test")`` for it). Raises :class:`~langnav.errors.DataError` on any fault; nothing is
    returned in part.
    """
    root, features = Path(root), Path(features)
    if isinstance(splits, str):
        splits = (splits,)
    splits = list(dict.fromkeys(splits))
    if not splits:
        raise InvalidArgumentError("splits is empty: name at least one split (e.g. 'train')")
    refs_path, inst_path = _check_layout(root, dataset, split_by, features)
    refs = read_refs(refs_path)
    present: list[str] = []
    for i, ref in enumerate(refs):
        split = _field(ref, "split", refs_path, f"refs[{i}]")
        if not isinstance(split, str):
            raise DataError(f"split must be a string, found {split!r}", file=refs_path, record=f"refs[{i}]")
        if split not in present:
            present.append(split)
    unknown = [s for s in splits if s not in present]
    if unknown:
        raise DataError(
            f"no split {', '.join(map(repr, unknown))}; the refs hold {', '.join(map(repr, present)) if present else 'no refs'}",
            file=refs_path,
        )
    inst = _Instances(inst_path)
    rows = _scene_rows(refs, refs_path, inst, splits)
    needed = sorted({a for split_rows in rows.values() for _, _, cands, _ in split_rows for a in cands})
    location = {a: inst.location(a) for a in needed}
    vectors = read_features(features, needed)
    dim = len(vectors[needed[0]])
    return {split: _to_scenes(rows[split], inst, location, vectors, dim) for split in splits}


def _to_scenes(rows: list[tuple], inst: _Instances, location: dict, vectors: dict, dim: int) -> Scenes:
    S, K = len(rows), max(len(cands) for _, _, cands, _ in rows)
    visual = np.zeros((S, K, dim), np.float32)
    loc = np.zeros((S, K, LOCATION_DIM), np.float32)
    mask = np.zeros((S, K), bool)
    category = np.full((S, K), -1, np.int64)
    target = np.empty(S, np.int64)
    for i, (_, _, cands, t) in enumerate(rows):
        k = len(cands)
        mask[i, :k] = True
        visual[i, :k] = np.stack([vectors[a] for a in cands])
        loc[i, :k] = np.stack([location[a] for a in cands])
        category[i, :k] = [inst.category[a] for a in cands]
        target[i] = t
    return Scenes(
        visual=visual,
        location=loc,
        mask=mask,
        category=category,
        target=target,
        count=mask.sum(1).astype(np.int64),
        kind=np.full(S, _SPARSE, np.int64),
        expressions=[text for _, text, _, _ in rows],
        ids=[sid for sid, _, _, _ in rows],
    )
