"""cv2.Rodrigues in both directions, for tests/opencv_rotation.rs.

Inputs are generated here from a fixed seed and written beside OpenCV's answers. Arrays are raw
little-endian float64 files `<name>.f64` (row-major), listed with their shapes in `header.json`.

vector -> matrix (`v2m_*`): random rvecs, tiny angles down to 1e-12 (and below DBL_EPSILON),
angles near pi from both sides, exactly pi, axis-aligned ones and angles beyond pi. OpenCV's
matrix (9) and 3x9 Jacobian (27) per rvec. For a subset (`ref_*`) an independent 100-digit
reference of R and dR/dr, computed with Python's decimal module from R = I + a[r]x + b[r]x^2.

matrix -> vector (`m2v_*`): rotation matrices made from known rvecs (`m2v_truth`; NaN where no
truth is known), near-identity, near-pi, exactly pi, and slightly non-orthogonal ones (noise
1e-9..1e-3; their truth is the rvec of the polar factor, computed with numpy's SVD and
Rodrigues, so it is only as good as that, recorded in `m2v_polar` as the polar factor itself).
`special.json`: what OpenCV returns for inputs overcam rejects (entries beyond 100, NaN, a
reflection, the zero matrix); a NaN entry is written as null.
"""

import json
import math
import pathlib
from decimal import Decimal, getcontext

import cv2
import numpy as np

SEED = 20261213


def _write(out: pathlib.Path, arrays: dict) -> None:
    header = {}
    for name, arr in arrays.items():
        a = np.ascontiguousarray(np.asarray(arr, dtype="<f8"))
        a.tofile(out / f"{name}.f64")
        header[name] = list(a.shape)
    (out / "header.json").write_text(json.dumps(header, indent=1))


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _rvecs(rng) -> np.ndarray:
    out = []
    # Random axes, angles uniform in [0, pi].
    out += list(_unit(rng, 1000) * rng.uniform(0, math.pi, size=(1000, 1)))
    # Beyond pi (OpenCV accepts any norm).
    out += list(_unit(rng, 200) * rng.uniform(math.pi, 3 * math.pi, size=(200, 1)))
    # Tiny angles 1e-12 .. 1e-1, and a few below / at DBL_EPSILON.
    exps = rng.uniform(-12, -1, size=400)
    out += list(_unit(rng, 400) * (10.0**exps)[:, None])
    eps = np.finfo(float).eps
    for t in [0.0, 1e-300, 1e-17, 1e-16, eps * 0.999, eps, eps * 1.001, 1e-15, 1e-13, 1e-12]:
        out += list(_unit(rng, 3) * t)
    # Near pi from both sides.
    for k in range(1, 17):
        d = 10.0 ** (-k)
        out += list(_unit(rng, 12) * (math.pi - d))
        out += list(_unit(rng, 12) * (math.pi + d))
    # Exactly pi: random axes and axis-aligned / diagonal axes of both signs.
    out += list(_unit(rng, 100) * math.pi)
    for axis in np.vstack([np.eye(3), -np.eye(3), [[1, 1, 0], [1, 0, 1], [0, 1, 1], [1, -1, 0], [1, 1, 1], [-1, 1, -1]]]):
        axis = axis / np.linalg.norm(axis)
        for t in [math.pi, 0.5, math.pi / 2, 1e-6, 2.5, math.pi - 1e-7]:
            out.append(axis * t)
    return np.array(out, dtype=float)


# ---- 100-digit reference -------------------------------------------------------------------

def _sin_cos(x: Decimal):
    getcontext().prec += 10
    s, c = Decimal(0), Decimal(0)
    term = Decimal(1)  # x^n / n!
    n = 0
    tiny = Decimal(10) ** (-(getcontext().prec + 5))
    while True:
        if n % 4 == 0:
            c += term
        elif n % 4 == 1:
            s += term
        elif n % 4 == 2:
            c -= term
        else:
            s -= term
        n += 1
        term = term * x / n
        if abs(term) < tiny and n > 4:
            break
    getcontext().prec -= 10
    return +s, +c


def _skew(v):
    return [[Decimal(0), -v[2], v[1]], [v[2], Decimal(0), -v[0]], [-v[1], v[0], Decimal(0)]]


def _mm(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _reference(rvec):
    """R and dR/dr_i (3x9, row-major flattening) of rvec, exact to ~1e-90."""
    getcontext().prec = 100
    r = [Decimal(float(v)) for v in rvec]
    t2 = sum(v * v for v in r)
    if t2 == 0:
        alpha, beta = Decimal(1), Decimal(1) / 2
        gamma, delta = Decimal(-1) / 3, Decimal(-1) / 12
    else:
        t = t2.sqrt()
        s, c = _sin_cos(t)
        alpha = s / t
        beta = (1 - c) / t2
        gamma = (t * c - s) / (t2 * t)
        delta = (t * s - 2 * (1 - c)) / (t2 * t2)
    k = _skew(r)
    k2 = _mm(k, k)
    eye = [[Decimal(int(i == j)) for j in range(3)] for i in range(3)]
    rot = [[eye[i][j] + alpha * k[i][j] + beta * k2[i][j] for j in range(3)] for i in range(3)]
    jac = []
    for i in range(3):
        e = _skew([Decimal(int(i == j)) for j in range(3)])
        ek, ke = _mm(e, k), _mm(k, e)
        d = [[alpha * e[a][b] + beta * (ek[a][b] + ke[a][b]) + r[i] * (gamma * k[a][b] + delta * k2[a][b])
              for b in range(3)] for a in range(3)]
        jac.append([float(d[a][b]) for a in range(3) for b in range(3)])
    return [float(rot[a][b]) for a in range(3) for b in range(3)], jac


# ---- matrices -> vectors -------------------------------------------------------------------

def _matrices(rng):
    mats, truth, polar = [], [], []

    def exact(rv):
        rv = np.asarray(rv, dtype=float)
        R, _ = cv2.Rodrigues(rv)
        mats.append(R.ravel())
        truth.append(rv)
        polar.append(R.ravel())

    for rv in _unit(rng, 800) * rng.uniform(0, math.pi, size=(800, 1)):
        exact(rv)
    # Near identity: OpenCV returns 0 below sin(theta) = 1e-5.
    for e in rng.uniform(-14, -2, size=300):
        exact(_unit(rng, 1)[0] * 10.0**e)
    # Near pi (theta <= pi), and exactly pi.
    for k in range(1, 16):
        for axis in _unit(rng, 15):
            exact(axis * (math.pi - 10.0 ** (-k)))
    for axis in _unit(rng, 60):
        exact(axis * math.pi)
    for axis in np.vstack([np.eye(3), [[1, 1, 0], [1, 0, 1], [0, 1, 1], [1, -1, 0], [1, 1, 1]]]):
        exact(axis / np.linalg.norm(axis) * math.pi)
    exact([0.0, 0.0, 0.0])
    # Slightly non-orthogonal: truth is the polar factor's rvec.
    for e in rng.uniform(-9, -3, size=300):
        rv = _unit(rng, 1)[0] * rng.uniform(0, math.pi)
        R, _ = cv2.Rodrigues(rv)
        M = R + rng.normal(size=(3, 3)) * 10.0**e
        u, _, vt = np.linalg.svd(M)
        P = u @ vt
        mats.append(M.ravel())
        truth.append([math.nan] * 3)
        polar.append(P.ravel())
    return np.array(mats), np.array(truth), np.array(polar)


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    rvecs = _rvecs(rng)
    rots, jacs = [], []
    for rv in rvecs:
        R, J = cv2.Rodrigues(rv.reshape(3, 1))
        assert J.shape == (3, 9)
        rots.append(R.ravel())
        jacs.append(J.ravel())
    # Reference on every 7th rvec plus every tiny / near-pi one (the hard cases).
    theta = np.linalg.norm(rvecs, axis=1)
    pick = [i for i in range(len(rvecs)) if i % 7 == 0 or theta[i] < 1e-3 or abs(theta[i] - math.pi) < 1e-3]
    ref_r, ref_j = [], []
    for i in pick:
        R, J = _reference(rvecs[i])
        ref_r.append(R)
        ref_j.append(J)

    mats, truth, polar = _matrices(rng)
    cv_rvecs = []
    for M in mats:
        r, _ = cv2.Rodrigues(M.reshape(3, 3))
        cv_rvecs.append(r.ravel())

    _write(out, {
        "v2m_rvec": rvecs,
        "v2m_r": np.array(rots),
        "v2m_jac": np.array(jacs),
        "ref_index": np.array(pick, dtype=float),
        "ref_r": np.array(ref_r),
        "ref_jac": np.array(ref_j),
        "m2v_matrix": mats,
        "m2v_cv": np.array(cv_rvecs),
        "m2v_truth": truth,
        "m2v_polar": polar,
    })

    special = {}
    big = np.eye(3)
    big[1, 2] = 101.0
    nan = np.eye(3)
    nan[0, 0] = math.nan
    for name, M in [("entry_beyond_100", big), ("nan", nan), ("reflection", np.diag([1.0, 1.0, -1.0])),
                    ("zero", np.zeros((3, 3)))]:
        r, _ = cv2.Rodrigues(M)
        special[name] = {"matrix": [None if math.isnan(v) else v for v in M.ravel()], "opencv": r.ravel().tolist()}
    (out / "special.json").write_text(json.dumps(special, indent=1))
