"""Import as a door: crafted zips must not write, delete or poison anything (issue 20).

Every crafted zip is built here from a real tiny export (``tests/fixtures/hostile_zips.py``),
with its digests recomputed as an attacker would. :data:`IMPORT_CASES` run through the
bad-input harness (``tests/fixtures/bad_input.py``, the "zips (import)" table): each must
exit 2 with a message naming what is wrong, and nothing may appear or go outside the store
(the victim folder of each case lies beside the store and must survive untouched).
"""

from __future__ import annotations

import json
import stat
import zipfile
from pathlib import Path
from typing import Any

import pytest
from bad_input import Case, Invocation, run_case, tally
from hostile_zips import (
    base_export,
    keys_of,
    manifest_of,
    marker_of,
    read_members,
    reseal_run,
    rewrite,
    run_files,
    seal,
    set_marker,
    store_run,
    write_sweep,
    write_zip,
)

VICTIM_TEXT = "must survive"


def _victim(folder: Path) -> Path:
    victim = folder / "victim"
    victim.mkdir(exist_ok=True)
    (victim / "keep.txt").write_text(VICTIM_TEXT)
    return victim


def _import(folder: Path, members_edit: Any, *extra: str) -> Invocation:
    _victim(folder)
    write_sweep(folder)
    rewrite(folder / "x.zip", lambda m: members_edit(m, folder))
    return Invocation(["import", "x.zip", "sweep.yaml", *extra], store="store.zarr")


def _add_member(members: dict[str, bytes], name: str, data: bytes) -> None:
    """Add a member to the first run, listed in its marker and the manifest (resealed)."""
    key = keys_of(members)[0]
    members[name] = data
    marker = marker_of(members, key)
    import hashlib

    rel = name[len(f"runs/{key}/") :] if name.startswith(f"runs/{key}/") else name
    marker["files"][rel] = {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    set_marker(members, key, marker)
    seal(members)


def _zip_slip(m: dict[str, bytes], folder: Path) -> None:
    key = keys_of(m)[0]
    _add_member(m, f"runs/{key}/../../../victim/pwned.txt", b"owned")


def _absolute_after_key(m: dict[str, bytes], folder: Path) -> None:
    key = keys_of(m)[0]
    _add_member(m, f"runs/{key}/{(folder / 'victim' / 'pwned.txt').absolute()}", b"owned")


def _absolute_member(m: dict[str, bytes], folder: Path) -> None:
    _add_member(m, str((folder / "victim" / "pwned.txt").absolute()), b"owned")


def _rekey(m: dict[str, bytes], new: str) -> None:
    """Rename the first run to the key ``new`` everywhere (manifest, members, marker)."""
    key = keys_of(m)[0]
    for name in [n for n in m if key in n]:
        m[name.replace(key, new)] = m.pop(name)
    marker = marker_of(m, new)
    marker["key"] = new
    set_marker(m, new, marker)
    manifest = manifest_of(m)
    manifest["runs"] = [new if k == key else k for k in manifest["runs"]]
    manifest["provenance"] = {
        (new if k == key else k): v for k, v in manifest.get("provenance", {}).items()
    }
    seal(m, manifest)


def _listed_key(key: str) -> Any:
    def edit(m: dict[str, bytes], folder: Path) -> None:
        manifest = manifest_of(m)
        manifest["runs"].append(key)
        seal(m, manifest)

    return edit


def _absolute_key(m: dict[str, bytes], folder: Path) -> None:
    _rekey(m, str((folder / "victim").absolute()))


def _dotdot_key(m: dict[str, bytes], folder: Path) -> None:
    _rekey(m, "../outside")


def _symlink(m: dict[str, bytes], folder: Path) -> list[Any]:
    key = keys_of(m)[0]
    name = f"runs/{key}/size/c/0"
    link = zipfile.ZipInfo(name)
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    target = str((folder / "victim" / "keep.txt").absolute()).encode()
    m[name] = target
    reseal_run(m, key)
    seal(m)
    return [(link if n == name else n, d) for n, d in m.items()]


def _duplicate(m: dict[str, bytes], folder: Path) -> list[Any]:
    key = keys_of(m)[0]
    name = f"runs/{key}/size/c/0"
    return [*m.items(), (name, m[name][:-1] + b"\0")]


def _edit_summary(**changes: Any) -> Any:
    def edit(m: dict[str, bytes], folder: Path) -> None:
        key = keys_of(m)[0]
        marker = marker_of(m, key)
        marker["summary"].update(changes)
        set_marker(m, key, marker)
        reseal_run(m, key)  # the attacker recomputes summary_sha256 too
        seal(m)

    return edit


def _edit_array(name: str, **changes: Any) -> Any:
    def edit(m: dict[str, bytes], folder: Path) -> None:
        key = keys_of(m)[0]
        meta = json.loads(m[f"runs/{key}/{name}/zarr.json"])
        meta.update(changes)
        m[f"runs/{key}/{name}/zarr.json"] = json.dumps(meta).encode()
        reseal_run(m, key)
        seal(m)

    return edit


def _bad_provenance(m: dict[str, bytes], folder: Path) -> None:
    key = keys_of(m)[0]
    manifest = manifest_of(m)
    manifest["provenance"][key]["params"]["seed"] += 100  # valid, but another run's
    seal(m, manifest)


def _case(id: str, edit: Any, field: str, value: str) -> Case:
    return Case(id, lambda folder, e=edit: _import(folder, e), field, value)


IMPORT_CASES = [
    _case("zip-slip member (../ segments)", _zip_slip, "member", "'..' segment"),
    _case("absolute path after the run key", _absolute_after_key, "member", "not a normalised"),
    _case("absolute member", _absolute_member, "member", "absolute path"),
    _case("absolute run key", _absolute_key, "member", "not a normalised"),
    _case("../ run key", _dotdot_key, "member", "'..' segment"),
    _case("../ run key in the manifest alone", _listed_key("../outside"), "manifest", "runs.2"),
    _case("absolute run key in the manifest alone", _listed_key("/etc"), "manifest", "'/etc'"),
    _case("symlink member", _symlink, "member", "symbolic link"),
    _case("duplicate member names", _duplicate, "members named twice", "size/c/0"),
    _case("inf in the summary", _edit_summary(eta=float("inf")), "refused", "summary.eta"),
    _case("NaN in the summary", _edit_summary(kernel_seconds=float("nan")), "refused", "nan"),
    _case("count beyond int64", _edit_summary(n_avalanches=[10**30]), "refused", "n_avalanches"),
    _case("wrong type in the summary", _edit_summary(L="8"), "refused", "summary.L"),
    _case(
        "10^12-element array header",
        _edit_array("size", shape=[10**12]),
        "refused",
        "not backed by its",
    ),
    _case("wrong dtype", _edit_array("size", data_type="object"), "refused", "data_type"),
    _case("forged provenance record", _bad_provenance, "refused", "hash to run key"),
    _case(
        "summary that is not its data's",
        _edit_summary(n_avalanches=[1]),
        "refused",
        "disagrees with its data in ['n_avalanches']",
    ),
]


@pytest.mark.parametrize("case", IMPORT_CASES, ids=lambda c: c.id)
def test_a_hostile_zip_is_refused_clearly_and_touches_nothing_outside_the_store(
    case: Case, tmp_path: Path
) -> None:
    out = run_case(case, tmp_path)
    assert out.kind == "clear", out.explain()
    assert not out.wrote and not out.removed, out.explain()
    assert (tmp_path / "victim" / "keep.txt").read_text() == "must survive"
    assert sorted(p.name for p in (tmp_path / "victim").iterdir()) == ["keep.txt"]
    assert not (tmp_path.parent / "outside").exists()


def test_the_harness_counts_every_zip_and_all_are_clear(tmp_path: Path) -> None:
    counts, wrote, notes = tally(IMPORT_CASES, tmp_path)
    assert counts["clear"] == len(IMPORT_CASES) >= 17, notes
    assert wrote == 0, notes


def test_one_bad_run_is_refused_by_name_and_the_other_imports(tmp_path: Path) -> None:
    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.config import load_sweep
    from cascadesweep.sweep.stored import verify_run_summary

    out = run_case(_case("inf", _edit_summary(eta=float("inf")), "", ""), tmp_path)
    bad, good = keys_of(read_members(base_export()))
    assert out.code == 2 and f"run {bad} refused" in out.message, out.explain()
    assert "imported 1 runs" in out.message
    store = RunStore(load_sweep(tmp_path / "sweep.yaml").store)
    assert store.complete_keys() == {good} and verify_run_summary(store, good)
    assert not (Path(store.url) / "runs" / bad).exists()
    assert not any(store.local_backend.writes_dir.iterdir())  # nothing half-written left behind


def test_the_untouched_export_imports_with_its_provenance(tmp_path: Path) -> None:
    out = run_case(_case("base", lambda m, f: None, "", ""), tmp_path)
    assert out.code == 0, out.explain()
    assert "imported 2 runs" in out.message and "provenance unknown" not in out.message
    assert "digests prove the bytes arrived intact" in out.message


def test_an_old_export_without_provenance_records_imports_as_provenance_unknown(
    tmp_path: Path,
) -> None:
    def strip(m: dict[str, bytes], folder: Path) -> None:
        manifest = manifest_of(m)
        del manifest["provenance"]
        seal(m, manifest)

    out = run_case(_case("old", strip, "", ""), tmp_path)
    assert out.code == 0, out.explain()
    assert "provenance unknown" in out.message
    assert "2 of the 2 runs imported have the sweep file's parameters" in out.message


def test_a_declared_bomb_is_refused_before_it_is_read(tmp_path: Path) -> None:
    """A member declaring 300 MiB (deflated zeros, 1000-fold) is refused from the directory."""
    import tracemalloc
    import zlib

    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.archive import ExportError
    from cascadesweep.sweep.portable import import_runs

    members = read_members(base_export())
    key = keys_of(members)[0]
    bomb = tmp_path / "bomb.zip"
    write_zip(bomb, {n: d for n, d in members.items() if n != f"runs/{key}/size/c/0"})
    with zipfile.ZipFile(bomb, "a", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        with zf.open(f"runs/{key}/size/c/0", "w", force_zip64=True) as fh:
            block = bytes(2**20)
            for _ in range(300):
                fh.write(block)
    assert bomb.stat().st_size < 3 * 2**20
    store = RunStore(tmp_path / "store.zarr")
    tracemalloc.start()
    try:
        with pytest.raises(ExportError, match=r"declares 314572800 bytes|zip bomb"):
            import_runs(bomb, store)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20 * 2**20, f"peak {peak / 2**20:.1f} MiB"
    assert zlib  # deflate is what makes the bomb small
    assert not store.exists()


def test_a_member_larger_than_its_marker_says_is_never_read_whole(tmp_path: Path) -> None:
    """16 MiB under a name whose marker lists 100 bytes: the run is refused, memory bounded."""
    import tracemalloc

    from cascadesweep.storage.store import RunStore
    from cascadesweep.sweep.portable import import_runs

    def grow(m: dict[str, bytes], folder: Path) -> None:
        key = keys_of(m)[0]
        m[f"runs/{key}/size/c/0"] = bytes(16 * 2**20)
        seal(m)  # the manifest agrees; the marker still lists the true size

    path = rewrite(tmp_path / "big.zip", lambda m: grow(m, tmp_path))
    store = RunStore(tmp_path / "store.zarr")
    tracemalloc.start()
    try:
        report = import_runs(path, store)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    bad = keys_of(read_members(base_export()))[0]
    assert "size/c/0 declares 16777216 bytes" in report.refused[bad]
    assert len(report.added) == 1
    assert peak < 8 * 2**20, f"peak {peak / 2**20:.1f} MiB"


def test_a_symlink_inside_the_store_cannot_redirect_a_delete_or_a_write(tmp_path: Path) -> None:
    from cascadesweep.errors import StoreError
    from cascadesweep.storage.store import RunStore

    members = read_members(base_export())
    key = keys_of(members)[0]
    victim = _victim(tmp_path)
    store = RunStore(tmp_path / "store.zarr")
    store.ensure()
    (Path(store.url) / "runs" / key).symlink_to(victim, target_is_directory=True)
    with pytest.raises(StoreError, match="outside"):
        store.invalidate(key)
    with pytest.raises(StoreError, match="outside"):
        store_run(store, members, key)
    with pytest.raises(StoreError, match="not a run key"):
        store.invalidate("../victim")
    with pytest.raises(StoreError, match="leaves its group"):
        store.put_run(key, {"../../victim/x": b"1"}, {"key": key, "files": {}})
    assert sorted(p.name for p in victim.iterdir()) == ["keep.txt"]
    assert (victim / "keep.txt").read_text() == VICTIM_TEXT


def test_a_forged_run_passes_its_digests_but_not_re_simulation(tmp_path: Path) -> None:
    """Avalanche sizes x7 with every digest recomputed: only --verify-physics catches it."""
    from cascadesweep.storage.store import RunStore

    members = read_members(base_export())
    forged_key = keys_of(members)[0]
    source = RunStore(tmp_path / "src.zarr")
    prefix, files = f"runs/{forged_key}/", run_files(members, forged_key)
    store_run(source, members, forged_key)
    import zarr

    size = zarr.open_array(Path(source.url) / "runs" / forged_key / "size", mode="r+")
    size[:] = size[:] * 7  # the chunk rewritten in place, the metadata untouched
    folder = Path(source.url) / "runs" / forged_key
    for path in folder.rglob("*"):
        if path.is_file():
            members[prefix + path.relative_to(folder).as_posix()] = path.read_bytes()
    assert members[prefix + "size/c/0"] != files["size/c/0"]
    from cascadesweep.summary import run_summary

    marker = marker_of(members, forged_key)  # the forger recomputes the summary too
    marker["summary"] = {
        **run_summary(forged_key, source.open_group(forged_key)),
        "kernel_seconds": 1.0,
    }
    set_marker(members, forged_key, marker)
    reseal_run(members, forged_key)
    seal(members)

    def build(folder: Path, *extra: str) -> Invocation:
        write_sweep(folder)
        write_zip(folder / "x.zip", members)
        return Invocation(["import", "x.zip", "sweep.yaml", *extra], store="store.zarr")

    trusting = run_case(Case("forged", build, "", ""), tmp_path / "a")
    assert trusting.code == 0, trusting.explain()  # what a digest cannot prove
    checking = run_case(
        Case("forged", lambda f: build(f, "--verify-physics", "--verify-fraction", "1"), "", ""),
        tmp_path / "b",
    )
    assert checking.code == 2, checking.explain()
    assert f"run {forged_key} refused: re-simulated from its parameters" in checking.message
    assert "size/c/0" in checking.message
    assert "re-simulated bit for bit: 1 runs identical" in checking.message
    kept = RunStore(tmp_path / "b" / "store.zarr").complete_keys()
    assert forged_key not in kept and len(kept) == 1


def test_verify_fraction_needs_verify_physics_and_a_share(tmp_path: Path) -> None:
    from bad_input import invoke

    write_sweep(tmp_path)
    code, output, _ = invoke(["import", "x.zip", "sweep.yaml", "--verify-fraction", "2"], tmp_path)
    assert code == 2 and "--verify-fraction: 2.0 is not in (0, 1]" in output
    code, output, _ = invoke(
        ["import", "x.zip", "sweep.yaml", "--verify-fraction", "0.5"], tmp_path
    )
    assert code == 2 and "needs --verify-physics" in output


def test_store_option_imports_into_another_store(tmp_path: Path) -> None:
    from bad_input import invoke

    from cascadesweep.storage.store import RunStore

    write_sweep(tmp_path)
    code, output, _ = invoke(
        ["import", str(base_export()), "sweep.yaml", "--store", "elsewhere.zarr"], tmp_path
    )
    assert code == 0, output
    assert len(RunStore(tmp_path / "elsewhere.zarr").complete_keys()) == 2
    assert not (tmp_path / "store.zarr").exists()
    (tmp_path / "afile").write_text("x")
    code, output, _ = invoke(
        ["import", str(base_export()), "sweep.yaml", "--store", "afile"], tmp_path
    )
    assert code == 2 and "--store: afile exists and is not a folder" in output
