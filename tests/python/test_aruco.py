"""overcam.aruco against cv2.aruco (opencv-contrib-python-headless 4.14.0.94) on the same numpy
arrays: every ArUco photo set of OVERCAM_DATA (the dictionary each image uses is in its
set.json) and images rendered here with cv2's marker generator.

What is compared, and how exactly (the Rust cross-checks, tests/opencv_decode.rs, assert the
same of the library):
- ids: the same values in the same order; the (N, 1) int32 array, or None when nothing is found;
- corners: a tuple of (1, 4, 2) float32 arrays equal to cv2's bit for bit with
  CORNER_REFINE_NONE (integer contour corners) and with CORNER_REFINE_CONTOUR in parity mode
  (`opencvArithmetic = True`) and with CORNER_REFINE_SUBPIX (SUBPIX_TOL_PX = 0);
- rejected candidates: the same tuple of (1, 4, 2) float32 arrays, bit for bit.

Run by tests/run.sh after it builds the wheel; by hand:
    pip install target/wheels/overcam-*.whl && pytest tests/python
Without the shared photographs (OVERCAM_DATA, default ../shared/data) the photo tests are
skipped, and fail under CI=true.
"""

import json
import os
import pathlib
import threading
import time

import cv2
import numpy as np
import pytest

import overcam
import overcam.aruco as oa

REPO = pathlib.Path(__file__).resolve().parents[2]
DATA = pathlib.Path(os.environ.get("OVERCAM_DATA", REPO.parent / "shared" / "data"))
CI = os.environ.get("CI") == "true"

# SUBPIX: cornerSubPix on the same integer corners is bit-exact (tests/opencv_decode.rs,
# SUBPIX_TOL_PX = 0), and the integer corners are cv2's here (asserted first), so 0 px. The
# Rust test of the full detector allows 0.1 px (SUBPIX_DETECT_TOL_PX) for images where the
# integer corners differ; on these images none does (measured: 0 px on 957 photo markers).
SUBPIX_TOL_PX = 0.0


def photo_images():
    """(set, file, dictionary spec) of every image of every ArUco set of DATA (each image's
    dictionary in set.json) and of every ChArUco set (one dictionary for the set)."""
    if not (DATA / "README.md").is_file():
        return []
    out = []
    for set_json in sorted(DATA.glob("*/set.json")):
        meta = json.loads(set_json.read_text())
        if meta.get("kind") == "aruco":
            for name, info in sorted(meta["images"].items()):
                out.append((set_json.parent.name, name, info["dictionary"]))
        elif meta.get("kind") == "charuco":
            for p in sorted(set_json.parent.iterdir()):
                if p.suffix.lower() in (".jpg", ".jpeg", ".png"):
                    out.append((set_json.parent.name, p.name, meta["dictionary"]))
    return out


PHOTOS = photo_images()


def no_data():
    msg = f"the shared photographs are not at {DATA} (set OVERCAM_DATA)"
    if CI:
        pytest.fail(msg)
    pytest.skip(msg)


def dictionaries(set_dir: pathlib.Path, spec: str):
    """The same dictionary in cv2 and in overcam: a DICT_* name or `custom:<yaml file>`."""
    if spec.startswith("custom:"):
        path = set_dir / spec[len("custom:"):]
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        theirs = cv2.aruco.Dictionary()
        theirs.readDictionary(fs.root())
        return theirs, oa.Dictionary.load(path)
    number = getattr(cv2.aruco, spec)
    assert getattr(oa, spec) == number
    return cv2.aruco.getPredefinedDictionary(number), oa.getPredefinedDictionary(number)


def params_pair(method: int, parity: bool = False):
    theirs = cv2.aruco.DetectorParameters()
    theirs.cornerRefinementMethod = method
    ours = oa.DetectorParameters()
    ours.cornerRefinementMethod = method
    ours.opencvArithmetic = parity
    return theirs, ours


def check_types(result):
    """cv2's output types: a 3-tuple, corner tuples of (1, 4, 2) float32 arrays, ids (N, 1)
    int32 or None (then no corners)."""
    assert isinstance(result, tuple) and len(result) == 3
    corners, ids, rejected = result
    assert isinstance(corners, tuple) and isinstance(rejected, tuple)
    for q in corners + rejected:
        assert isinstance(q, np.ndarray)
        assert q.shape == (1, 4, 2) and q.dtype == np.float32
    if ids is None:
        assert corners == ()
    else:
        assert isinstance(ids, np.ndarray)
        assert ids.dtype == np.int32 and ids.shape == (len(corners), 1)


def assert_same(ours, theirs, label, corner_tol=0.0):
    """Same ids in the same order, same rejected list; corners equal (corner_tol = 0) or
    within corner_tol pixels. Returns the worst corner difference, pixels."""
    check_types(ours)
    check_types(theirs)
    oc, oi, orj = ours
    tc, ti, trj = theirs
    if ti is None:
        assert oi is None, f"{label}: overcam found ids {oi.ravel().tolist()}, cv2 none"
    else:
        assert oi is not None, f"{label}: overcam found nothing, cv2 ids {ti.ravel().tolist()}"
        assert oi.ravel().tolist() == ti.ravel().tolist(), (
            f"{label}: ids overcam {oi.ravel().tolist()}, cv2 {ti.ravel().tolist()}")
    worst = 0.0
    for k, (a, b) in enumerate(zip(oc, tc)):
        d = float(np.abs(a.astype(np.float64) - b.astype(np.float64)).max())
        worst = max(worst, d)
        if corner_tol == 0.0:
            assert np.array_equal(a, b), f"{label}: marker {k} corners {a.tolist()} vs cv2 {b.tolist()}"
        else:
            assert d <= corner_tol, f"{label}: marker {k} corners {d:.4f} px from cv2's"
    assert len(orj) == len(trj), f"{label}: {len(orj)} rejected, cv2 {len(trj)}"
    for k, (a, b) in enumerate(zip(orj, trj)):
        assert np.array_equal(a, b), f"{label}: rejected {k} {a.tolist()} vs cv2 {b.tolist()}"
    return worst


def detect_both(image, spec_dicts, method=cv2.aruco.CORNER_REFINE_NONE, parity=False):
    theirs_d, ours_d = spec_dicts
    tp, op = params_pair(method, parity)
    theirs = cv2.aruco.ArucoDetector(theirs_d, tp).detectMarkers(image)
    ours = oa.ArucoDetector(ours_d, op).detectMarkers(image)
    return ours, theirs


# ---- photographs ------------------------------------------------------------------------


def test_photo_sets_present():
    """The shared data has ArUco sets, so the parametrized tests below are not vacuous."""
    if not PHOTOS:
        no_data()
    assert len({s for s, _, _ in PHOTOS}) >= 5


@pytest.mark.parametrize("set_name,file,spec", PHOTOS, ids=[f"{s}/{f}" for s, f, _ in PHOTOS])
def test_photo_matches_cv2(set_name, file, spec):
    set_dir = DATA / set_name
    bgr = cv2.imread(str(set_dir / file), cv2.IMREAD_COLOR)
    assert bgr is not None, f"cv2 cannot read {set_dir / file}"
    dicts = dictionaries(set_dir, spec)
    label = f"{set_name}/{file}"
    # The BGR array as cv2.imread returns it (grey conversion on both sides), and grey.
    ours, theirs = detect_both(bgr, dicts)
    assert_same(ours, theirs, f"{label} BGR")
    assert theirs[1] is not None, f"{label}: cv2 finds no marker (the set says it has some)"
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    ours_g, theirs_g = detect_both(gray, dicts)
    assert_same(ours_g, theirs_g, f"{label} grey")
    ours_c, theirs_c = detect_both(gray, dicts, cv2.aruco.CORNER_REFINE_CONTOUR, parity=True)
    assert_same(ours_c, theirs_c, f"{label} CONTOUR parity")
    ours_s, theirs_s = detect_both(gray, dicts, cv2.aruco.CORNER_REFINE_SUBPIX)
    assert_same(ours_s, theirs_s, f"{label} SUBPIX", corner_tol=SUBPIX_TOL_PX)


# ---- rendered images --------------------------------------------------------------------


def render(dict_number, ids, size=(720, 960), seed=0, blur=1.2, noise=4.0):
    """Markers of `ids` on a grey background, each under its own perspective warp, then blur
    and Gaussian noise: a grey uint8 image (rows, columns = size)."""
    rng = np.random.default_rng(seed)
    d = cv2.aruco.getPredefinedDictionary(dict_number)
    h, w = size
    img = np.full((h, w), 200, np.uint8)
    cols = int(np.ceil(np.sqrt(len(ids))))
    cell_w, cell_h = w // cols, h // int(np.ceil(len(ids) / cols))
    for k, mid in enumerate(ids):
        side = int(min(cell_w, cell_h) * rng.uniform(0.45, 0.6))
        marker = cv2.aruco.generateImageMarker(d, int(mid), side, borderBits=1)
        # white quiet zone around the marker
        pad = side // 6
        tile = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
        s = tile.shape[0]
        src = np.float32([[0, 0], [s, 0], [s, s], [0, s]])
        cx = (k % cols) * cell_w + cell_w / 2
        cy = (k // cols) * cell_h + cell_h / 2
        half = s / 2
        dst = np.float32([[cx - half, cy - half], [cx + half, cy - half],
                          [cx + half, cy + half], [cx - half, cy + half]])
        dst += rng.uniform(-0.15, 0.15, dst.shape).astype(np.float32) * s
        m = cv2.getPerspectiveTransform(src, dst)
        warped = cv2.warpPerspective(tile, m, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)
        mask = cv2.warpPerspective(np.full_like(tile, 255), m, (w, h), flags=cv2.INTER_NEAREST)
        img[mask > 0] = warped[mask > 0]
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    img = np.clip(img.astype(np.float64) + rng.normal(0, noise, img.shape), 0, 255)
    return img.astype(np.uint8)


RENDERED = [
    (cv2.aruco.DICT_4X4_50, [3, 17, 0, 42, 9, 25], 1),
    (cv2.aruco.DICT_5X5_1000, [999, 123, 7, 500], 2),
    (cv2.aruco.DICT_6X6_250, [1, 2, 3, 4, 5, 6, 249], 6),
    (cv2.aruco.DICT_7X7_100, [11, 77], 4),
    (cv2.aruco.DICT_ARUCO_ORIGINAL, [0, 1023, 512], 5),
    (cv2.aruco.DICT_APRILTAG_36h11, [0, 100, 586, 300], 6),
    (cv2.aruco.DICT_APRILTAG_16h5, [0, 5, 29], 7),
]


@pytest.mark.parametrize("dict_number,ids,seed", RENDERED, ids=[f"dict{d}-seed{s}" for d, _, s in RENDERED])
def test_rendered_matches_cv2(dict_number, ids, seed):
    gray = render(dict_number, ids, seed=seed)
    dicts = (cv2.aruco.getPredefinedDictionary(dict_number), oa.getPredefinedDictionary(dict_number))
    ours, theirs = detect_both(gray, dicts)
    assert theirs[1] is not None and sorted(theirs[1].ravel().tolist()) == sorted(ids), (
        f"cv2 finds {None if theirs[1] is None else theirs[1].ravel().tolist()} of {ids}: the render is unfit")
    assert_same(ours, theirs, f"rendered dict {dict_number}")
    ours_c, theirs_c = detect_both(gray, dicts, cv2.aruco.CORNER_REFINE_CONTOUR, parity=True)
    assert_same(ours_c, theirs_c, f"rendered dict {dict_number} CONTOUR parity")
    ours_s, theirs_s = detect_both(gray, dicts, cv2.aruco.CORNER_REFINE_SUBPIX)
    assert_same(ours_s, theirs_s, f"rendered dict {dict_number} SUBPIX", corner_tol=SUBPIX_TOL_PX)


@pytest.fixture(scope="module")
def scene():
    gray = render(cv2.aruco.DICT_4X4_50, [3, 17, 0, 42, 9, 25], seed=11)
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    theirs = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters()).detectMarkers(gray)
    assert theirs[1] is not None and len(theirs[1]) == 6
    return gray, theirs


def ours_on(image):
    return oa.ArucoDetector(oa.getPredefinedDictionary(oa.DICT_4X4_50), oa.DetectorParameters()).detectMarkers(image)


def test_layouts_grey_bgr_bgra(scene):
    """HxW, HxWx1, BGR and BGRA arrays of the same grey scene give cv2's answer on the grey."""
    gray, theirs = scene
    bgr = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    bgra = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGRA)
    bgra[..., 3] = 7  # alpha is ignored, as cv2.cvtColor(COLOR_BGRA2GRAY) ignores it
    for name, image in [("HxW", gray), ("HxWx1", gray[..., None]), ("BGR", bgr), ("BGRA", bgra)]:
        assert_same(ours_on(image), theirs, name)


def test_colour_conversion_is_cv2s():
    """A colour image (channels differ) gives what cv2 gives on the same BGR array, and on
    cv2.cvtColor(BGRA2GRAY) of the BGRA one."""
    gray = render(cv2.aruco.DICT_4X4_50, [1, 2, 3, 4], seed=21)
    rng = np.random.default_rng(5)
    bgr = np.stack([gray, gray, gray], axis=-1).astype(np.int16)
    bgr += rng.integers(-40, 41, bgr.shape, dtype=np.int16)
    bgr = np.clip(bgr, 0, 255).astype(np.uint8)
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    theirs = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters()).detectMarkers(bgr)
    assert theirs[1] is not None
    assert_same(ours_on(bgr), theirs, "BGR")
    bgra = cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA)
    theirs_a = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters()).detectMarkers(
        cv2.cvtColor(bgra, cv2.COLOR_BGRA2GRAY))
    assert_same(ours_on(bgra), theirs_a, "BGRA")


def test_non_contiguous_arrays(scene):
    """Strided views (a crop of a larger array, every other column of a doubled one, a flip
    flipped back, Fortran order) give the answer of their C-contiguous copy."""
    gray, theirs = scene
    h, w = gray.shape
    big = np.zeros((h + 20, w + 30), np.uint8)
    big[10:10 + h, 15:15 + w] = gray
    doubled = np.repeat(gray, 2, axis=1)
    flipped = gray[::-1, ::-1].copy()[::-1, ::-1]
    fortran = np.asfortranarray(gray)
    bgr = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    bgr_planar = np.ascontiguousarray(bgr.transpose(2, 0, 1)).transpose(1, 2, 0)
    views = [("crop", big[10:10 + h, 15:15 + w]), ("strided", doubled[:, ::2]),
             ("negative strides", flipped), ("Fortran", fortran), ("planar BGR", bgr_planar)]
    for name, view in views:
        assert not view.flags.c_contiguous, name
        assert np.array_equal(view[..., 0] if view.ndim == 3 else view, gray), name
        assert_same(ours_on(view), theirs, name)


def test_legacy_detect_markers_function(scene):
    """cv2.aruco.detectMarkers(image, dictionary, parameters=...), OpenCV's function before the
    ArucoDetector class, gives the same as the class."""
    gray, theirs = scene
    d = oa.getPredefinedDictionary(oa.DICT_4X4_50)
    assert_same(oa.detectMarkers(gray, d), theirs, "detectMarkers(image, dictionary)")
    p = oa.DetectorParameters()
    p.cornerRefinementMethod = oa.CORNER_REFINE_SUBPIX
    tp = cv2.aruco.DetectorParameters()
    tp.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    theirs_s = cv2.aruco.detectMarkers(gray, cv2.aruco.getPredefinedDictionary(0), parameters=tp)
    assert_same(oa.detectMarkers(gray, d, parameters=p), theirs_s, "detectMarkers SUBPIX")


def test_no_marker():
    """Nothing to find: cv2's ((), None, ()) on a flat image; on noise the same empty corners
    and None, and the same rejected candidates as cv2."""
    flat = np.full((480, 640), 128, np.uint8)
    ours = ours_on(flat)
    assert ours == ((), None, ())
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    assert cv2.aruco.ArucoDetector(d).detectMarkers(flat) == ((), None, ())
    rng = np.random.default_rng(3)
    noise = cv2.GaussianBlur(rng.integers(0, 256, (480, 640), dtype=np.uint8), (0, 0), 2.0)
    theirs = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters()).detectMarkers(noise)
    ours = ours_on(noise)
    assert theirs[0] == () and theirs[1] is None
    assert_same(ours, theirs, "noise")


# ---- the API around detectMarkers -------------------------------------------------------


def test_version_matches_the_crate():
    cargo = (REPO / "Cargo.toml").read_text()
    ws = cargo[cargo.index("[workspace.package]"):]
    version = ws.split('version = "', 1)[1].split('"', 1)[0]
    assert overcam.__version__ == version


def test_detector_parameters_have_cv2_names_and_defaults():
    """Every attribute overcam shares with cv2.aruco.DetectorParameters has cv2's default."""
    theirs = cv2.aruco.DetectorParameters()
    ours = oa.DetectorParameters()
    names = [a for a in dir(theirs) if not a.startswith("_") and not callable(getattr(theirs, a))]
    shared = [a for a in names if hasattr(ours, a)]
    missing = sorted(set(names) - set(shared))
    # cv2 fields overcam does not have (yet), named so that a new one shows up here.
    assert missing == [], f"cv2 DetectorParameters fields overcam lacks: {missing}"
    for a in shared:
        t, o = getattr(theirs, a), getattr(ours, a)
        if isinstance(t, float):
            assert o == pytest.approx(t, rel=1e-7), a
        else:
            assert o == t, a
    ours.adaptiveThreshWinSizeMax = 33
    assert ours.adaptiveThreshWinSizeMax == 33


def test_detector_parameters_are_used(scene):
    """A changed parameter reaches the detector, as in cv2 (a huge minimum perimeter rate
    leaves no marker)."""
    gray, _ = scene
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    tp, op = cv2.aruco.DetectorParameters(), oa.DetectorParameters()
    tp.minMarkerPerimeterRate = op.minMarkerPerimeterRate = 2.0
    theirs = cv2.aruco.ArucoDetector(d, tp).detectMarkers(gray)
    ours = oa.ArucoDetector(oa.getPredefinedDictionary(0), op).detectMarkers(gray)
    assert theirs[1] is None
    assert_same(ours, theirs, "minMarkerPerimeterRate = 2")
    det = oa.ArucoDetector(oa.getPredefinedDictionary(0))
    det.setDetectorParameters(op)
    assert det.getDetectorParameters().minMarkerPerimeterRate == 2.0
    assert det.detectMarkers(gray)[1] is None


def test_stubs_match_the_module():
    """overcam/_overcam.pyi (shipped in the wheel) names exactly what the extension module has:
    its functions and classes, and each class's public methods and attributes."""
    import ast
    import importlib.resources

    ext = overcam._overcam
    text = importlib.resources.files("overcam").joinpath("_overcam.pyi").read_text()
    tree = ast.parse(text)
    top = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign):
            top.add(node.target.id)
        if isinstance(node, ast.ClassDef) and not issubclass(getattr(ext, node.name), Exception):
            stubbed = set()
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and (not item.name.startswith("_") or item.name == "__len__"):
                    stubbed.add(item.name)
                elif isinstance(item, ast.AnnAssign):
                    stubbed.add(item.target.id)
            cls = getattr(ext, node.name)
            real = {n for n in dir(cls) if not n.startswith("_")} | ({"__len__"} & set(dir(cls)))
            assert stubbed == real, f"{node.name}: stub only {sorted(stubbed - real)}, module only {sorted(real - stubbed)}"
    real_top = {n for n in dir(ext) if not n.startswith("__")} | {"__version__"}
    assert top - {"_Corners"} == real_top, f"stub only {sorted(top - real_top)}, module only {sorted(real_top - top)}"
    assert importlib.resources.files("overcam").joinpath("py.typed").is_file()


def test_constants_are_cv2s():
    names = [n for n in dir(oa) if n.startswith(("DICT_", "CORNER_REFINE_"))]
    assert len(names) == 25
    for n in names:
        assert getattr(oa, n) == getattr(cv2.aruco, n), n


def test_dictionary():
    for n in range(22):
        ours, theirs = oa.getPredefinedDictionary(n), cv2.aruco.getPredefinedDictionary(n)
        assert ours.markerSize == theirs.markerSize, n
        assert ours.maxCorrectionBits == theirs.maxCorrectionBits, n
        assert len(ours) == theirs.bytesList.shape[0], n
    det = oa.ArucoDetector()
    assert det.getDictionary().name == "4x4_50"
    det.setDictionary(oa.getPredefinedDictionary(oa.DICT_6X6_250))
    assert det.getDictionary().markerSize == 6


# ---- errors -----------------------------------------------------------------------------


@pytest.mark.parametrize("image,words", [
    (np.zeros((48, 64), np.float32), ["dtype uint8", "float32", "(48, 64)"]),
    (np.zeros((48, 64, 3), np.float64), ["dtype uint8", "float64", "(48, 64, 3)"]),
    (np.zeros((48, 64), np.uint16), ["dtype uint8", "uint16"]),
    (np.zeros((0, 0), np.uint8), ["0x0"]),
    (np.zeros((0, 64), np.uint8), ["64x0"]),
    (np.zeros((48, 64, 2), np.uint8), ["HxW", "(48, 64, 2)"]),
    (np.zeros((4, 48, 64, 3), np.uint8), ["HxW", "(4, 48, 64, 3)"]),
    (np.zeros(64, np.uint8), ["HxW", "(64,)"]),
    ([[0, 1], [2, 3]], ["numpy.ndarray", "list"]),
    ("image.png", ["numpy.ndarray", "str"]),
    (None, ["numpy.ndarray", "NoneType"]),
], ids=["float32", "3-D float64", "uint16", "empty", "no rows", "2 channels", "4-D", "1-D",
        "list", "path", "None"])
def test_bad_image(image, words):
    with pytest.raises(overcam.ImageError) as e:
        ours_on(image)
    msg = str(e.value)
    assert msg.startswith("detectMarkers:"), msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"
    assert isinstance(e.value, overcam.Error)


def test_bad_parameters():
    with pytest.raises(overcam.ParameterError, match="0 to 21"):
        oa.getPredefinedDictionary(22)
    with pytest.raises(overcam.ParameterError, match="0 to 21"):
        oa.getPredefinedDictionary(-1)
    p = oa.DetectorParameters()
    p.cornerRefinementMethod = 3
    with pytest.raises(overcam.ParameterError, match="cornerRefinementMethod = 3"):
        oa.ArucoDetector(oa.getPredefinedDictionary(0), p)
    p = oa.DetectorParameters()
    p.adaptiveThreshWinSizeMin = 2
    with pytest.raises(overcam.ParameterError, match="adaptiveThreshWinSizeMin"):
        oa.ArucoDetector(oa.getPredefinedDictionary(0), p)
    with pytest.raises(TypeError):
        oa.ArucoDetector("DICT_4X4_50")


def test_missing_dictionary_file(tmp_path):
    missing = tmp_path / "no_such_dict.yml"
    with pytest.raises(overcam.FileError) as e:
        oa.Dictionary.load(missing)
    assert "no_such_dict.yml" in str(e.value)
    bad = tmp_path / "bad.yml"
    bad.write_text("not: a dictionary\n")
    with pytest.raises(overcam.FileError, match="bad.yml"):
        oa.Dictionary.load(bad)


def test_panic_becomes_an_exception():
    """A Rust panic reaches Python as overcam.InternalError; the interpreter goes on."""
    with pytest.raises(overcam.InternalError, match="deliberate panic"):
        overcam._overcam._panic_for_test()
    assert ours_on(np.full((32, 32), 9, np.uint8)) == ((), None, ())


# ---- the GIL ----------------------------------------------------------------------------


def test_one_detector_shared_by_threads(scene):
    """Threads detecting with one detector while another reads and replaces its parameters:
    every call gives cv2's answer, none deadlocks."""
    gray, theirs = scene
    det = oa.ArucoDetector(oa.getPredefinedDictionary(oa.DICT_4X4_50), oa.DetectorParameters())
    results, errors = [], []

    def work():
        try:
            for _ in range(4):
                results.append(det.detectMarkers(gray))
        except Exception as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    while any(t.is_alive() for t in threads):
        det.setDetectorParameters(det.getDetectorParameters())
    for t in threads:
        t.join(timeout=60)
    assert not errors, errors
    assert len(results) == 12
    for r in results:
        assert_same(r, theirs, "threaded")


def test_detect_markers_releases_the_gil():
    """While one thread is inside detectMarkers another runs Python: the longest pause the
    main thread sees is well below one detection's time (were the GIL held, it would be the
    whole detection)."""
    rng = np.random.default_rng(9)
    big = cv2.resize(render(cv2.aruco.DICT_4X4_50, list(range(12)), seed=9), (3840, 2880))
    big = np.clip(big.astype(np.int16) + rng.integers(-6, 7, big.shape, dtype=np.int16), 0, 255).astype(np.uint8)
    det = oa.ArucoDetector(oa.getPredefinedDictionary(0), oa.DetectorParameters())
    t0 = time.perf_counter()
    det.detectMarkers(big)
    alone = time.perf_counter() - t0
    assert alone > 0.05, f"one detection takes {alone * 1e3:.0f} ms: too short to tell"
    gaps = []
    for _ in range(3):
        done = threading.Event()
        t = threading.Thread(target=lambda: (det.detectMarkers(big), done.set()))
        last = time.perf_counter()
        worst = 0.0
        t.start()
        while not done.is_set():
            now = time.perf_counter()
            worst = max(worst, now - last)
            last = now
        # The pause that ends with the detection (the loop may have been waiting at its test)
        worst = max(worst, time.perf_counter() - last)
        t.join()
        gaps.append(worst)
        if worst < alone / 2:
            return
    pytest.fail(f"main thread paused {[round(g * 1e3) for g in gaps]} ms during detections of {alone * 1e3:.0f} ms")
