"""--in-place and --check, and the pre-commit hooks with the real `pre-commit` in temporary
git repositories: try-repo on this repository, and the README's .pre-commit-config.yaml with
`pre-commit install` and `git commit`."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from gltf_framecull.shell.cli import main

ASSETS = ["chain.glb", "layouts.gltf", "layouts.bin"]
GIT = shutil.which("git")
needs_git = pytest.mark.skipif(GIT is None, reason="git is not installed")


def files_with_times(folder: Path) -> dict[str, tuple[bytes, int]]:
    """Every file below `folder` (hidden ones too, .git aside): bytes and mtime."""
    return {
        p.relative_to(folder).as_posix(): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and ".git" not in p.relative_to(folder).parts
    }


def copy_assets(synthetic: Path, folder: Path, names: list[str] = ASSETS) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copy(synthetic / name, folder / name)


def test_check_writes_nothing_and_exits_1_then_0_after_in_place(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy_assets(synthetic, tmp_path)
    files = [str(tmp_path / "chain.glb"), str(tmp_path / "layouts.gltf")]
    before = files_with_times(tmp_path)
    assert main(["--check", *files]) == 1
    out = capsys.readouterr().out
    assert all(f"would change  {f}: not processed by gltf-framecull yet" in out for f in files)
    assert "2 of 2 files would change" in out
    assert files_with_times(tmp_path) == before  # not one byte, not one temporary file
    assert main(["--in-place", *files]) == 0
    after = files_with_times(tmp_path)
    assert after.keys() == before.keys()  # the .gltf kept its .bin's name, nothing stray
    assert all(after[n][0] != before[n][0] for n in before)
    capsys.readouterr()
    assert main(["--check", *files]) == 0
    assert "2 files up to date" in capsys.readouterr().out
    assert main(["--in-place", *files]) == 0
    assert files_with_times(tmp_path) == after  # not even rewritten with the same bytes
    assert main(["--check", "--keys", "shared", *files]) == 1  # other settings


def test_in_place_keeps_a_bin_of_another_name(synthetic: Path, tmp_path: Path) -> None:
    copy_assets(synthetic, tmp_path, ["layouts.gltf", "layouts.bin"])
    (tmp_path / "layouts.gltf").rename(tmp_path / "hero.gltf")
    assert main(["--in-place", str(tmp_path / "hero.gltf")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hero.gltf", "layouts.bin"]
    assert '"uri": "layouts.bin"' in (tmp_path / "hero.gltf").read_text()
    assert main(["--check", str(tmp_path / "hero.gltf")]) == 0


def test_check_of_a_bad_file_exits_2(
    synthetic: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy_assets(synthetic, tmp_path, ["chain.glb"])
    (tmp_path / "bad.glb").write_bytes(b"not glTF")
    assert main(["--check", str(tmp_path / "chain.glb"), str(tmp_path / "bad.glb")]) == 2
    captured = capsys.readouterr()
    assert "would change" in captured.out and "bad.glb" in captured.err
    assert len(captured.err.strip().splitlines()) == 1


def git(folder: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([GIT, *args], cwd=folder, check=True, capture_output=True, text=True)


def git_repo(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    git(folder, "init", "-q", "-b", "main")
    git(folder, "config", "user.email", "artist@example.com")
    git(folder, "config", "user.name", "Artist")
    git(folder, "config", "commit.gpgsign", "false")
    return folder


@pytest.fixture(scope="module")
def hook_repo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """This working tree as a committed git repository (what try-repo and a config's `repo:`
    install from): tracked files and new files that are not ignored. Returns (path, commit)."""
    if GIT is None:
        pytest.skip("git is not installed")
    listed = subprocess.run(
        [GIT, "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
    )
    if listed.returncode != 0:
        pytest.skip(f"{ROOT} is not a git repository")
    repo = git_repo(tmp_path_factory.mktemp("hook-repo"))
    for name in filter(None, listed.stdout.decode().split("\0")):
        if (ROOT / name).is_file():
            (repo / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, repo / name)
    assert (repo / ".pre-commit-hooks.yaml").is_file()
    git(repo, "add", "-A")
    git(repo, "commit", "-q", "-m", "snapshot")
    return repo, git(repo, "rev-parse", "HEAD").stdout.strip()


def pre_commit(art: Path, home: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PRE_COMMIT_HOME": str(home), "PRE_COMMIT_COLOR": "never"}
    return subprocess.run(
        [sys.executable, "-m", "pre_commit", *args],
        cwd=art,
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )


def tree_bytes(folder: Path) -> dict[str, bytes]:
    return {name: content for name, (content, _) in files_with_times(folder).items()}


@needs_git
def test_try_repo_modifies_then_passes(
    hook_repo: tuple[Path, str], synthetic: Path, tmp_path: Path
) -> None:
    """`pre-commit try-repo` runs both hooks of .pre-commit-hooks.yaml (in-place, then
    check): the first run modifies the files, the second passes and changes nothing."""
    repo, _ = hook_repo
    art = git_repo(tmp_path / "art")
    copy_assets(synthetic, art)
    git(art, "add", "-A")
    original = tree_bytes(art)
    first = pre_commit(art, tmp_path / "home", "try-repo", str(repo), "--all-files")
    assert first.returncode == 1, first.stdout + first.stderr
    assert re.search(r"gltf-framecull \(cull[^\n]*Failed", first.stdout), first.stdout
    assert "files were modified by this hook" in first.stdout
    assert re.search(r"gltf-framecull check[^\n]*Passed", first.stdout), first.stdout
    processed = tree_bytes(art)
    assert processed.keys() == original.keys()
    assert all(processed[n] != original[n] for n in original)
    git(art, "add", "-A")
    second = pre_commit(art, tmp_path / "home", "try-repo", str(repo), "--all-files")
    assert second.returncode == 0, second.stdout + second.stderr
    assert second.stdout.count("Passed") == 2
    assert tree_bytes(art) == processed


def readme_config() -> str:
    """The .pre-commit-config.yaml snippet of the README."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## In an art repository: pre-commit", 1)[1]
    return re.search(r"```yaml\n(.*?)```", section, re.S).group(1)


@needs_git
def test_readme_config_commit_and_check_hook(
    hook_repo: tuple[Path, str], synthetic: Path, tmp_path: Path
) -> None:
    """The README's snippet (with this repository's path and commit), `pre-commit install`,
    then `git commit`: the first commit stops with the files processed, the second commits
    them. The check hook then fails on a new file only, and writes nothing."""
    repo, commit = hook_repo
    config = readme_config()
    assert "id: gltf-framecull\n" in config
    config = re.sub(r"repo: .*", f"repo: {repo}", config)
    config = re.sub(r"rev: .*", f"rev: {commit}", config)
    art = git_repo(tmp_path / "art")
    (art / ".pre-commit-config.yaml").write_text(config)
    copy_assets(synthetic, art)
    home = tmp_path / "home"
    assert pre_commit(art, home, "install").returncode == 0
    git(art, "add", "-A")
    original = tree_bytes(art)
    first = subprocess.run(
        [GIT, "commit", "-m", "characters"],
        cwd=art,
        capture_output=True,
        text=True,
        env={**os.environ, "PRE_COMMIT_HOME": str(home)},
    )
    assert first.returncode != 0
    assert "files were modified by this hook" in first.stdout + first.stderr
    assert git(art, "rev-list", "--all").stdout == ""  # nothing committed
    processed = tree_bytes(art)
    assert all(processed[n] != original[n] for n in ASSETS)
    git(art, "add", "-A")
    env = {**os.environ, "PRE_COMMIT_HOME": str(home)}
    second = subprocess.run(
        [GIT, "commit", "-m", "characters"], cwd=art, capture_output=True, text=True, env=env
    )
    assert second.returncode == 0, second.stdout + second.stderr
    for name in ASSETS:
        committed = subprocess.run(
            [GIT, "show", f"HEAD:{name}"], cwd=art, capture_output=True, check=True
        ).stdout
        assert committed == processed[name], name
    # The check hook (for CI): a new, unprocessed file fails it; nothing is written.
    (art / ".pre-commit-config.yaml").write_text(
        config.replace("id: gltf-framecull\n", "id: gltf-framecull-check\n")
    )
    copy_assets(synthetic, art, ["multi.glb"])
    git(art, "add", "-A")
    before = files_with_times(art)
    check = pre_commit(art, home, "run", "--all-files")
    assert check.returncode == 1, check.stdout + check.stderr
    assert "would change  multi.glb" in check.stdout and "chain.glb" not in check.stdout
    assert files_with_times(art) == before
