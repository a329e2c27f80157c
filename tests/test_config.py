"""The strict YAML config system: one-level inheritance, overrides, unknown and retired keys, types, dumps."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from udga.config import ConfigError, config_to_dict, dump_yaml
from udga.engine.schema import Config, config_from_dict, load_config

ROOT = Path(__file__).resolve().parents[1]


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def test_defaults_are_the_schema_defaults(tmp_path):
    cfg = load_config(write(tmp_path / "empty.yaml", ""))
    assert cfg == Config()


def test_inheritance_child_wins_and_merges_sections(tmp_path):
    write(tmp_path / "base.yaml", "train:\n  epochs: 3\n  seed: 7\noptim:\n  lr: 0.1\n")
    child = write(tmp_path / "sub" / "child.yaml", "base: ../base.yaml\ntrain:\n  epochs: 5\n")
    cfg = load_config(child)
    assert cfg.train.epochs == 5  # child wins
    assert cfg.train.seed == 7  # sibling key kept from the base
    assert cfg.optim.lr == 0.1


def test_a_list_of_bases_merges_in_order_then_the_file(tmp_path):
    write(tmp_path / "model.yaml", "train:\n  epochs: 3\n  seed: 7\noptim:\n  lr: 0.1\n")
    write(tmp_path / "task.yaml", "train:\n  epochs: 4\noptim:\n  warmup_iters: 9\n")
    child = write(tmp_path / "c.yaml", "base: [model.yaml, task.yaml]\noptim:\n  warmup_iters: 11\n")
    cfg = load_config(child)
    assert (cfg.train.epochs, cfg.train.seed, cfg.optim.lr, cfg.optim.warmup_iters) == (4, 7, 0.1, 11)


def test_a_base_with_its_own_base_is_an_error_naming_both_files(tmp_path):
    write(tmp_path / "grand.yaml", "train:\n  epochs: 3\n")
    parent = write(tmp_path / "parent.yaml", "base: grand.yaml\n")
    child = write(tmp_path / "child.yaml", "base: [parent.yaml]\n")
    for c in (child, write(tmp_path / "single.yaml", "base: parent.yaml\n")):
        with pytest.raises(ConfigError, match="one level deep") as err:
            load_config(c)
        assert str(parent) in str(err.value) and str(c) in str(err.value)


@pytest.mark.parametrize("base, message", [
    ("[a.yaml, a.yaml]", "more than once"), ("[]", "non-empty list"), ("3", "file path"), ("[a.yaml, 3]", "file path"),
    ("c.yaml", "its own base"),
])
def test_malformed_base_is_an_error(tmp_path, base, message):
    write(tmp_path / "a.yaml", "")
    child = write(tmp_path / "c.yaml", f"base: {base}\n")
    with pytest.raises(ConfigError, match=message):
        load_config(child)


def test_circular_base_is_an_error(tmp_path):
    write(tmp_path / "a.yaml", "base: b.yaml\n")
    write(tmp_path / "b.yaml", "base: a.yaml\n")
    with pytest.raises(ConfigError, match="one level deep"):
        load_config(tmp_path / "a.yaml")


def test_missing_base_names_the_path(tmp_path):
    child = write(tmp_path / "c.yaml", "base: nowhere.yaml\n")
    with pytest.raises(ConfigError, match="nowhere.yaml"):
        load_config(child)


def test_dotted_overrides_beat_files_and_parse_types(tmp_path):
    path = write(tmp_path / "x.yaml", "optim:\n  lr: 0.1\n")
    cfg = load_config(path, ["optim.lr=1e-4", "data.source.root=/data/nuscenes", "data.input_size=[64, 176]", "train.max_iters=10"])
    assert cfg.optim.lr == pytest.approx(1e-4)
    assert isinstance(cfg.optim.lr, float)
    assert cfg.data.source.root == "/data/nuscenes"
    assert cfg.data.input_size == (64, 176)
    assert cfg.train.max_iters == 10


def test_optional_section_from_override(tmp_path):
    path = write(tmp_path / "x.yaml", "")
    cfg = load_config(path, ["data.target.root=/t", "data.target.format=lyft"])
    assert cfg.data.target.root == "/t" and cfg.data.target.format == "lyft"


def test_unknown_key_names_key_file_and_suggestions(tmp_path):
    path = write(tmp_path / "typo.yaml", "optim:\n  lrr: 0.1\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert "optim.lrr" in msg
    assert str(path) in msg
    assert "'lr'" in msg  # the closest valid key


def test_unknown_key_from_command_line_says_so(tmp_path):
    path = write(tmp_path / "x.yaml", "")
    with pytest.raises(ConfigError) as err:
        load_config(path, ["train.epoch=3"])
    assert "train.epoch" in str(err.value) and "command line" in str(err.value) and "'epochs'" in str(err.value)


def test_unknown_section(tmp_path):
    path = write(tmp_path / "x.yaml", "modle:\n  num_cameras: 6\n")
    with pytest.raises(ConfigError, match=r"modle.*did you mean 'model'"):
        load_config(path)


@pytest.mark.parametrize(
    "yaml_text, key",
    [
        ("train:\n  epochs: three\n", "train.epochs"),
        ("train:\n  epochs: 2.5\n", "train.epochs"),
        ("train:\n  overwrite: 1\n", "train.overwrite"),
        ("optim:\n  lr: fast\n", "optim.lr"),
        ("data:\n  input_size: [1, 2, 3]\n", "data.input_size"),
        ("data:\n  classes: car\n", "data.classes"),
        ("eval:\n  range: circle\n", "eval.range"),
        ("optim: 3\n", "optim"),
    ],
)
def test_wrong_types_name_the_key_and_file(tmp_path, yaml_text, key):
    path = write(tmp_path / "bad.yaml", yaml_text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert f"'{key}" in str(err.value)
    assert str(path) in str(err.value)


def test_unquoted_off_and_on_are_the_words_of_a_choice(tmp_path):
    """YAML 1.1 reads off / on as booleans: a choice spelled so still gets its word; a bool elsewhere stays an error."""
    cfg = load_config(write(tmp_path / "amp.yaml", "train:\n  amp: off\n  pin_memory: on\n"), ["train.compile_backbone=off"])
    assert (cfg.train.amp, cfg.train.pin_memory, cfg.train.compile_backbone) == ("off", "on", "off")
    assert load_config(tmp_path / "amp.yaml", ["train.amp=bf16"]).train.amp == "bf16"
    with pytest.raises(ConfigError, match=r"'train.amp'.*must be one of \['off', 'fp16', 'bf16'\], got True"):
        load_config(tmp_path / "amp.yaml", ["train.amp=true"])  # no choice is spelled true / on / yes


def test_yaml_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path / "broken.yaml", "train:\n  epochs: 3\n  seed: [1, 2\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert f"{path}:" in str(err.value)
    assert "syntax" in str(err.value)


def test_missing_config_names_the_path(tmp_path):
    with pytest.raises(ConfigError, match="not_here.yaml"):
        load_config(tmp_path / "not_here.yaml")


def test_override_without_equals_gives_usage(tmp_path):
    path = write(tmp_path / "x.yaml", "")
    with pytest.raises(ConfigError, match="usage: key.sub=value"):
        load_config(path, ["train.lr"])


def test_resolved_dump_round_trips(tmp_path):
    path = write(tmp_path / "x.yaml", "train:\n  epochs: 4\n")
    cfg = load_config(path, ["data.target.root=/t", "optim.lr=3e-4"])
    out = tmp_path / "work" / "config.yaml"
    dump_yaml(cfg, out)
    assert load_config(out) == cfg
    assert config_from_dict(config_to_dict(cfg)) == cfg


def _bases(path: Path) -> list[Path]:
    """The files a config's ``base:`` names (one path or a list), resolved next to it."""
    base = (yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("base")
    return [path.parent / name for name in ([base] if isinstance(base, str) else base or [])]


SHIPPED = [c for c in sorted((ROOT / "configs").rglob("*.yaml")) if "rigs" not in c.relative_to(ROOT / "configs").parts]
BASE_FOLDERS = ("model", "tasks", "methods")  # configs/[synthetic/]<folder>/: base files, which name no base


def test_shipped_configs_load_with_one_level_of_inheritance():
    assert len(SHIPPED) > 60
    for path in SHIPPED:
        cfg = load_config(path)
        assert cfg.data.input_size[0] % cfg.model.backbone.out_stride == 0, path
        for base in _bases(path):
            assert base.parent.name in BASE_FOLDERS, (path, base)
            assert not _bases(base), f"{base} (a base of {path}) has a base of its own"
        if path.parent.name in BASE_FOLDERS:
            assert not _bases(path), path
        else:  # a run config: a model preset first, then its task file
            bases = _bases(path)
            assert [b.parent.name for b in bases[:2]] == ["model", "tasks"], path
            assert path.stem.startswith(bases[1].stem + "_"), (path, bases[1])


@pytest.mark.parametrize("key, replacement", [("model.input_size", "data.input_size"),
                                              ("data.few_label.fraction", "--split"), ("data.few_label.file", "--split"),
                                              ("data.depth_stride", "model.backbone.out_stride")])
def test_retired_keys_are_errors_in_a_config_and_dropped_from_history(tmp_path, key, replacement):
    *sections, last = key.split(".")
    text = "".join(f"{'  ' * i}{s}:\n" for i, s in enumerate(sections)) + f"{'  ' * len(sections)}{last}: [64, 160]\n"
    path = write(tmp_path / "old.yaml", text)
    with pytest.raises(ConfigError, match="retired") as err:
        load_config(path)
    assert key in str(err.value) and str(path) in str(err.value) and replacement in str(err.value)
    assert load_config(path, history=True) == Config()  # an older run's config.yaml still loads
    stored = config_to_dict(Config())
    node = stored
    for s in sections:
        node = node[s]
    node[last] = [64, 160]
    assert config_from_dict(stored) == Config()  # a checkpoint's stored config too
    assert node[last] == [64, 160]  # and the caller's tree is left as it was


def check_task_configs(folder: Path, task: str) -> dict:
    """The config set of one task: DG/DT/Oracle pre-training, UDGA and the three baselines."""
    cfgs = {v: load_config(folder / f"{task}_{v}.yaml") for v in ("dg", "dt", "oracle", "udga", "fullft", "adapter", "ssf")}
    dg, dt = cfgs["dg"], cfgs["dt"]
    assert dg.loss.depth_weight == 0 and dg.loss.overlap_weight > 0 and dg.loss.photometric_weight > 0
    assert max(abs(a) for a in dg.data.augment.bev_rotation) > 0  # ext aug on
    assert dt.loss.depth_weight > 0 and dt.loss.overlap_weight == 0 and dt.loss.photometric_weight == 0
    assert dt.data.augment == dg.data.augment  # DT is stock BEVDepth: the same augmentation, BEV rotation included
    assert cfgs["oracle"].data.train_domain == "target" and cfgs["dg"].data.train_domain == "source"
    methods = {v: cfgs[v].adapters.method for v in ("udga", "fullft", "adapter", "ssf")}
    assert methods == {"udga": "adapter", "fullft": "full_ft", "adapter": "adapter", "ssf": "ssf"}
    assert cfgs["udga"].loss.overlap_weight > 0 and cfgs["adapter"].loss.overlap_weight == 0
    assert all(cfgs[v].data.train_domain == "target" for v in methods)
    assert cfgs["udga"].train.init_config == str(Path("configs") / folder.relative_to(ROOT / "configs") / f"{task}_dg.yaml")
    return cfgs


TASKS = ["lyft2nusc", "nusc2lyft", "waymo2nusc", "nusc2waymo"]


@pytest.mark.parametrize("task", TASKS)
def test_every_real_task_has_its_configs(task):
    dg = check_task_configs(ROOT / "configs", task)["dg"]
    assert dg.model.backbone.depth == 50 and dg.optim.lr == pytest.approx(2e-4) and dg.train.epochs == 24


@pytest.mark.parametrize("task", TASKS + ["nusc2nusc_height"])
def test_every_synthetic_task_has_its_configs(task):
    cfgs = check_task_configs(ROOT / "configs" / "synthetic", task)
    rigs = [Path(cfgs["dg"].data.source.root).name, Path(cfgs["dg"].data.target.root).name]
    assert "2".join(rigs) == task  # the synthetic rigs of the task's name


def run_tool(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "tools" / "train.py"), *args], cwd=cwd, capture_output=True, text=True)


def test_train_cli_writes_resolved_config(tmp_path):
    cfg_path = write(tmp_path / "x.yaml", "train:\n  epochs: 2\n")
    res = run_tool(str(cfg_path), f"train.work_dir={tmp_path / 'wd'}", "optim.lr=1e-3", "--dry-run", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    cfg = load_config(tmp_path / "wd" / "config.yaml")
    assert cfg.optim.lr == pytest.approx(1e-3) and cfg.train.epochs == 2


def test_train_cli_bad_input_is_one_clear_line(tmp_path):
    res = run_tool(str(tmp_path / "missing.yaml"), cwd=tmp_path)
    assert res.returncode == 2 and "missing.yaml" in res.stderr and "Traceback" not in res.stderr
    cfg_path = write(tmp_path / "x.yaml", "")
    res = run_tool(str(cfg_path), "train.lr", cwd=tmp_path)
    assert res.returncode == 2 and "usage: key.sub=value" in res.stderr
    res = run_tool(str(cfg_path), "train.lrr=1", cwd=tmp_path)
    assert res.returncode == 2 and "train.lrr" in res.stderr and "Traceback" not in res.stderr


def test_loading_a_config_imports_no_torch():
    """udga.config is standard library + YAML, and so is the root schema: every package with a config
    section keeps its ``__init__`` import-free (docs/ARCHITECTURE.md, "Package ``__init__``")."""
    code = (
        "import sys; import udga.config; from udga.engine.schema import load_config; "
        f"load_config({str(ROOT / 'configs/synthetic/lyft2nusc_udga.yaml')!r}); "
        "heavy = sorted(m for m in ('torch', 'torchvision', 'cv2', 'scipy', 'numpy') if m in sys.modules); "
        "assert not heavy, heavy"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
