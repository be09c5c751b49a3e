"""The numpy policy loader refuses crafted files: every field typed and ranged, sizes bounded."""

from __future__ import annotations

import json
import shutil
import tracemalloc
import zipfile

import numpy as np
import pytest

from agents.policy import JSON_NAME, MAX_ARRAY_BYTES, NPZ_NAME, POLICY_ROOT, load_policy

SHIPPED = POLICY_ROOT / "ppo-1ms" / "WedgeClutch-v0"


@pytest.fixture
def policy_dir(tmp_path):
    d = tmp_path / "p"
    shutil.copytree(SHIPPED, d)
    return d


def _edit_json(d, **changes):
    meta = json.loads((d / JSON_NAME).read_text())
    for key, value in changes.items():
        if key.startswith("norm_"):
            meta["obs_normalization"][key[5:]] = value
        else:
            meta[key] = value
    (d / JSON_NAME).write_text(json.dumps(meta))


def _arrays(d):
    with np.load(d / NPZ_NAME) as data:
        return {k: data[k] for k in data.files}


def test_the_shipped_copy_loads_and_acts_finite(policy_dir):
    ctrl = load_policy(policy_dir)
    a = ctrl.act(np.zeros(ctrl.spec.obs_dim))
    assert a.shape == (1,) and np.isfinite(a).all()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("norm_clip_obs", float("nan")),
        ("norm_clip_obs", -1.0),
        ("norm_clip_obs", 0.0),
        ("norm_clip_obs", "10"),
        ("norm_clip_obs", True),
        ("norm_epsilon", -1e-8),
        ("norm_epsilon", float("inf")),
        ("norm_epsilon", None),
        ("frame_stack", 1.5),
        ("frame_stack", "1"),
        ("frame_stack", 0),
        ("frame_stack", True),
        ("frame_stack", 10**9),
        ("n_layers", 2.5),
        ("n_layers", 10**6),
        ("env_id", None),
        ("env_id", ["WedgeClutch-v0"]),
        ("env_id", ""),
        ("env_kwargs", [1, 2]),
        ("activation", ["tanh"]),
        ("activation", "sigmoid"),
        ("action_mode", {"a": 1}),
        ("format_version", True),
        ("format_version", 2),
        ("obs_normalization", [10.0]),
    ],
)
def test_bad_metadata_fields_are_named(policy_dir, field, value):
    _edit_json(policy_dir, **{field: value})
    name = field.removeprefix("norm_")
    with pytest.raises(ValueError, match=name) as info:
        load_policy(policy_dir)
    assert str(policy_dir) in str(info.value)


def test_nan_json_constant_is_refused(policy_dir):
    """JSON's NaN literal (Python writes it) for clip_obs: refused, not a NaN controller."""
    text = (policy_dir / JSON_NAME).read_text().replace('"clip_obs": 10.0', '"clip_obs": NaN')
    assert "NaN" in text
    (policy_dir / JSON_NAME).write_text(text)
    with pytest.raises(ValueError, match="clip_obs"):
        load_policy(policy_dir)


@pytest.mark.parametrize("bad", ["nan_weight", "int_weight", "negative_var", "missing_b1"])
def test_bad_arrays_are_refused(policy_dir, bad):
    arrays = _arrays(policy_dir)
    if bad == "nan_weight":
        arrays["W1"] = arrays["W1"].copy()
        arrays["W1"][0, 0] = np.nan
    elif bad == "int_weight":
        arrays["W0"] = arrays["W0"].astype(np.int64)
    elif bad == "negative_var":
        arrays["obs_var"] = -np.abs(arrays["obs_var"]) - 1.0
    else:
        del arrays["b1"]
    np.savez(policy_dir / NPZ_NAME, **arrays)
    with pytest.raises(ValueError, match=NPZ_NAME):
        load_policy(policy_dir)


def test_an_expected_array_above_the_size_bound_is_not_decompressed(policy_dir):
    arrays = _arrays(policy_dir)
    arrays["W0"] = np.zeros(MAX_ARRAY_BYTES // 8 + 1024)
    np.savez_compressed(policy_dir / NPZ_NAME, **arrays)
    with pytest.raises(ValueError, match="too large"):
        load_policy(policy_dir)


def test_an_extra_compressed_member_costs_no_memory(policy_dir):
    """A 50M-element zero array added to policy.npz (a few hundred kB compressed) is never read."""
    n = 50_000_000
    with zipfile.ZipFile(policy_dir / NPZ_NAME, "a", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("junk.npy", "w", force_zip64=True) as fh:
            header = {"descr": "<f8", "fortran_order": False, "shape": (n,)}
            np.lib.format.write_array_header_2_0(fh, header)
            chunk = bytes(1 << 22)
            for _ in range(n * 8 // len(chunk)):
                fh.write(chunk)
            fh.write(bytes(n * 8 % len(chunk)))
    assert (policy_dir / NPZ_NAME).stat().st_size < 5 << 20
    tracemalloc.start()
    try:
        ctrl = load_policy(policy_dir)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 << 20, peak  # the junk array alone would be 400 MB
    assert ctrl.spec.obs_dim == 9
