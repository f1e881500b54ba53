"""Environments are found through the ``nesyro.envs`` entry points; a broken plug-in is one line."""

from __future__ import annotations

import sys
import textwrap
from importlib import metadata
from pathlib import Path

import pytest

from nesyro.envs import registry
from nesyro.envs.registry import EnvSpec, load_plugins, make, names, register, spec


@pytest.fixture
def fresh_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """An empty registry that has not looked at the entry points yet."""
    monkeypatch.setattr(registry, "_SPECS", {})
    monkeypatch.setattr(registry, "_loaded", False)


def _plugin_package(root: Path, name: str, body: str) -> None:
    pkg = root / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent(body), encoding="utf-8")


def test_built_ins_register_through_the_entry_point() -> None:
    eps = {e.name: e.value for e in metadata.entry_points(group=registry.GROUP)}
    assert eps.get("household") == "nesyro.domains.household:register_envs"
    assert {"tabletop", "realworld", "mujoco-tabletop"} <= set(names())
    s = spec("tabletop")
    assert s.domain.name == "household" and s.domain is spec("realworld").domain
    assert s.demos_path is not None and s.demos_path.is_file()
    assert s.epsilon_path is not None and s.epsilon_path.is_file()


def test_an_installed_distribution_adds_its_envs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fresh_registry: None
) -> None:
    """A real (temporary) distribution on sys.path: its dist-info names the entry point."""
    _plugin_package(
        tmp_path,
        "crate_plugin",
        """
        from nesyro.envs.registry import register

        def register_envs():
            import crates  # tests/envs/crates.py
            register(crates.SPEC)
        """,
    )
    info = tmp_path / "crate_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: crate-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[nesyro.envs]\ncrates = crate_plugin:register_envs\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    assert "crates" in names()
    assert "tabletop" in names()  # the built-ins still come through their own entry point
    env = make("crates")
    _, instruction, info_ = env.reset(0, {"task": "shelve-fruit", "level": "high"})
    assert instruction == "Put a fruit crate on the shelf"
    assert info_["essential"] == ["identity of crate_1", "identity of crate_2"]
    sys.modules.pop("crate_plugin", None)


def test_a_broken_plugin_is_one_line_and_the_others_load(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    fresh_registry: None,
) -> None:
    _plugin_package(tmp_path, "broken_plugin", "raise ImportError('needs the frobnicate extra')\n")
    _plugin_package(
        tmp_path,
        "good_plugin",
        """
        from nesyro.envs.registry import EnvSpec
        from nesyro.domains.household.domain import DOMAIN

        def specs():
            return [EnvSpec("good", lambda: None, DOMAIN)]
        """,
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    load_plugins(
        [
            metadata.EntryPoint("broken", "broken_plugin:register_envs", registry.GROUP),
            metadata.EntryPoint("good", "good_plugin:specs", registry.GROUP),
        ]
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "plug-in 'broken'" in err and "needs the frobnicate extra" in err
    assert "good" in registry._SPECS
    for mod in ("broken_plugin", "good_plugin"):
        sys.modules.pop(mod, None)


def test_unknown_names_and_bad_specs_are_one_line_errors(fresh_registry: None) -> None:
    register(EnvSpec("only", lambda: None, spec_domain()))
    with pytest.raises(ValueError, match=r"unknown environment .nope.; available: .*only"):
        make("nope")
    with pytest.raises(TypeError, match="takes an EnvSpec"):
        register("tabletop")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="must be one word"):
        EnvSpec("two words", lambda: None, spec_domain())


def spec_domain():  # type: ignore[no-untyped-def]
    from nesyro.domains.household.domain import DOMAIN

    return DOMAIN


class _DeletedFolderEntryPoint:
    """nesyro's own metadata naming a domain folder that was deleted from the tree."""

    name = "gone"
    value = "nesyro.domains.gone_domain:register_envs"
    module = "nesyro.domains.gone_domain"
    group = registry.GROUP
    dist = metadata.distribution("nesyro")

    def load(self) -> object:
        return metadata.EntryPoint(self.name, self.value, self.group).load()


def test_a_deleted_domain_folder_just_disappears(
    capsys: pytest.CaptureFixture[str], fresh_registry: None
) -> None:
    load_plugins([_DeletedFolderEntryPoint()])  # type: ignore[list-item]
    assert capsys.readouterr().err == ""
    assert registry._SPECS == {}
