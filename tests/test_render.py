"""Rendering: the physics trajectory of trainer.evaluate, the filmstrip and video that `python -m hrl_mjx.render`
writes, bad input, MUJOCO_GL, and load_run's scene overrides."""

import os

import numpy as np
import pytest
from PIL import Image

from cli_utils import cli
from hrl_mjx import default_mujoco_gl

EPISODES, LENGTH = 2, 50  # the trained fixture's episodes are 50 steps (cli_utils.TINY)
W, H, STRIP = 160, 120, 6


def test_evaluate_records_the_state_each_step_reached(trained):
  """info["qpos"][t] is the state after step t: its robot joints are next_obs[t]'s, and it moves."""
  import jax

  from hrl_mjx.evaluate import load_run

  trainer, state, _ = load_run(trained)
  # The same call as render.trajectory, so that the compiled program is shared.
  wb, _ = jax.jit(trainer.evaluate, static_argnums=(2, 3))(state, jax.random.PRNGKey(12345), EPISODES, True)
  qpos, next_obs = np.asarray(wb.info["qpos"]), np.asarray(wb.next_obs)
  assert qpos.shape == (LENGTH, EPISODES, trainer.env.mj_model.nq)
  assert wb.info["qvel"].shape == (LENGTH, EPISODES, trainer.env.mj_model.nv)
  np.testing.assert_allclose(qpos[..., :6], next_obs[..., :6], atol=1e-6)  # obs starts with the 6 robot joints
  assert np.abs(qpos[-1, :, :4] - qpos[0, :, :4]).max() > 0.05  # the arm moved over the episode


def test_load_run_starts_at_home_unless_told_otherwise(trained, tmp_path):
  """Evaluation and rendering read the paper's home starts: a run trained with near and held starts
  (the curricula) loads with both off, and with near_start=None as it trained."""
  import shutil

  from omegaconf import OmegaConf

  from hrl_mjx.evaluate import load_run

  run = str(tmp_path / "run")
  shutil.copytree(trained, run)
  cfg = OmegaConf.load(os.path.join(run, "config.yaml"))
  cfg.env.near_start, cfg.env.held_start = 0.2, 0.3
  OmegaConf.save(cfg, os.path.join(run, "config.yaml"))
  home, as_trained = load_run(run)[0].env.config, load_run(run, near_start=None)[0].env.config
  assert (home.near_start, home.held_start) == (0.0, 0.0)
  assert (as_trained.near_start, as_trained.held_start) == (0.2, 0.3)


def test_load_run_changes_the_scene_and_keeps_the_policy(trained):
  """env_overrides reach the loaded env's model (the claw's slide joints, damping 1 -> 20); the restored
  parameters are those the run trained."""
  import jax

  from hrl_mjx.evaluate import load_run

  (plain, p_state, _), (damped, d_state, _) = load_run(trained), load_run(trained, env_overrides={"finger_damping": 20.0})
  assert (plain.env.config.finger_damping, damped.env.config.finger_damping) == (1.0, 20.0)
  assert np.asarray(damped.env.mjx_model.dof_damping).max() == 20.0 > np.asarray(plain.env.mjx_model.dof_damping).max()
  for a, b in zip(*(jax.tree.leaves(s.worker_params) for s in (p_state, d_state))):
    np.testing.assert_array_equal(a, b)


def test_load_run_checks_env_overrides_against_the_runs_own_config(trained, tmp_path):
  """sim_dt=0.02 fits the default ctrl_dt (0.02 s) but not a run trained at ctrl_dt=0.01: refused with one line
  naming the key, before anything is built."""
  import shutil

  from omegaconf import OmegaConf

  from hrl_mjx.cli import UsageError
  from hrl_mjx.evaluate import load_run
  from hrl_mjx.runs import run_configs

  run = tmp_path / "fast"
  shutil.copytree(trained, run)
  cfg = OmegaConf.load(run / "config.yaml")
  cfg.env.ctrl_dt = 0.01
  OmegaConf.save(cfg, run / "config.yaml")
  assert run_configs(trained, env_overrides={"sim_dt": 0.02})[1].sim_dt == 0.02
  with pytest.raises(UsageError, match=r"^env: env.sim_dt=0.02 is invalid.*ctrl_dt=0.01"):
    load_run(str(run), env_overrides={"sim_dt": 0.02})


@pytest.fixture(scope="module")
def rendered(trained, tmp_path_factory):
  """What `python -m hrl_mjx.render run_dir=R ...` draws, through the function it calls (in this process, so that
  the tests here share its traced programs; test_install runs the command itself)."""
  from hrl_mjx.render import render

  out = tmp_path_factory.mktemp("render") / "out"
  drawn = render(trained, episodes=EPISODES, out=str(out), fps=25, width=W, height=H, strip_frames=STRIP)
  return out, drawn


def test_render_writes_a_filmstrip_row_per_episode(rendered):
  out, drawn = rendered
  assert drawn["filmstrip"] == str(out / "filmstrip.png") and drawn["frames"] == EPISODES * LENGTH
  strip = np.asarray(Image.open(out / "filmstrip.png").convert("RGB"))
  assert strip.shape == (EPISODES * H, STRIP * W, 3)
  tiles = strip.reshape(EPISODES, H, STRIP, W, 3).transpose(0, 2, 1, 3, 4)  # [episode, column, H, W, 3]
  band = tiles[:, :, :12, :60]  # the printed "t=.. alpha=.." on a black band
  assert np.all((band == 0).any(axis=(2, 3, 4))) and np.all((band > 200).any(axis=(2, 3, 4)))
  scene = tiles[:, :, 30:].astype(int)  # below the text
  assert np.abs(scene[:, 0] - scene[:, -1]).mean(axis=(1, 2, 3)).min() > 1.0  # the arm moves in each row
  assert np.abs(scene[0, 0] - scene[1, 0]).mean() > 0.1  # two episodes, two object positions


@pytest.mark.filterwarnings("ignore:os.fork")  # ffmpeg's subprocess
def test_render_writes_a_video_of_every_step(rendered):
  import imageio.v2 as imageio

  out, _ = rendered
  reader = imageio.get_reader(out / "episodes.mp4")
  frames = np.stack(list(reader.iter_data())).astype(int)  # list(reader) asks len(), which is inf
  meta = reader.get_meta_data()
  reader.close()
  assert frames.shape == (EPISODES * LENGTH, H, W, 3)
  assert meta["fps"] == 25
  scene = frames[:, 30:]
  assert np.abs(scene[0] - scene[LENGTH - 1]).mean() > 1.0  # motion, well above H.264's noise
  assert np.abs(scene[LENGTH - 1] - scene[LENGTH]).mean() > 0.1  # the second episode starts afresh


@pytest.mark.parametrize("arg, key", [("width=161", "width"), ("episodes=0", "episodes"), ("camera=top", "camera"),
                                      ("checkpoint=worst", "checkpoint"), ("epsiodes=2", "epsiodes")])
def test_bad_input_one_line_exit_2_nothing_written(trained, tmp_path, arg, key):
  proc = cli("hrl_mjx.render", f"run_dir={trained}", f"out={tmp_path / 'out'}", arg, check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and key in lines[0], proc.stderr
  assert not (tmp_path / "out").exists()


def test_bad_run_dir_writes_nothing(tmp_path):
  proc = cli("hrl_mjx.render", f"run_dir={tmp_path / 'none'}", check=False)
  assert proc.returncode == 2 and "run_dir" in proc.stderr and not (tmp_path / "none").exists()


@pytest.mark.parametrize("environ, libs, nvidia, expected", [
    ({"MUJOCO_GL": "glfw"}, {"EGL", "OSMesa"}, False, None),  # the user's choice stands
    ({"DISPLAY": ":0"}, {"EGL", "OSMesa"}, False, None),  # a screen: MuJoCo's default (glfw)
    ({}, {"EGL", "OSMesa"}, True, "egl"),  # GPU
    ({}, {"EGL", "OSMesa"}, False, "osmesa"),  # CPU with OSMesa
    ({}, {"EGL"}, False, "egl"),  # CPU without OSMesa (this machine): Mesa's EGL
    ({}, set(), False, None),
])
def test_default_mujoco_gl(environ, libs, nvidia, expected):
  assert default_mujoco_gl(environ, "linux", lambda name: name if name in libs else None, nvidia) == expected
  assert default_mujoco_gl(environ, "darwin", lambda name: name, nvidia) is None


def test_alpha_is_printed_only_where_it_pays(tmp_path, monkeypatch):
  """A flat run on the task reward (its alpha a stand-in 0.5) is drawn without "alpha=..."; a run paid with the
  blend of the sub-task rewards is drawn with it. Fake states of the scene, no trained policy: nothing compiles."""
  import mujoco
  from omegaconf import OmegaConf

  from hrl_mjx import render

  model = mujoco.MjModel.from_xml_path(render.SCENE)
  steps = 3
  qpos, qvel = np.tile(model.qpos0, (steps, 1, 1)), np.zeros((steps, 1, model.nv))
  env = type("Env", (), {"mj_model": model})
  monkeypatch.setattr(render, "check_args", lambda *args: None)
  monkeypatch.setattr(render, "trajectory", lambda *args, **kw: (env, qpos, qvel, np.full((steps, 1), 0.5), 7, None))
  text = {}
  for reward in ("task", "blended"):
    run = tmp_path / reward
    run.mkdir()
    OmegaConf.save(OmegaConf.create({"mode": "flat", "flat_reward": reward}), run / "config.yaml")
    drawn = render.render(str(run), episodes=1, out=str(run / "render"), width=W, height=H, strip_frames=steps)
    assert drawn["step"] == 7 and drawn["frames"] == steps
    band = np.asarray(Image.open(drawn["filmstrip"]).convert("RGB"))[:12, :W]  # the first tile's printed line
    text[reward] = np.flatnonzero((band > 200).any(axis=(0, 2)))  # the columns the white text covers
  assert text["task"].size and text["task"].max() + 20 < text["blended"].max()  # "t=0" against "t=0 alpha=0.50"


def test_video_falls_back_to_gif_without_ffmpeg(tmp_path, monkeypatch):
  import imageio_ffmpeg

  from hrl_mjx.render import _VideoWriter

  def missing():
    raise RuntimeError("No ffmpeg exe could be found")

  monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", missing)
  video = _VideoWriter(str(tmp_path), fps=20)
  for i in range(5):
    video.append(np.full((H, W, 3), 40 * i, np.uint8))
  video.close()
  gif = Image.open(video.path)
  assert video.path.endswith("episodes.gif") and gif.n_frames == 5 and gif.size == (W, H)
  assert gif.info["duration"] == 50  # 1000 ms / 20 fps


def test_render_draws_recorded_episodes_as_it_draws_the_run(trained, rendered, tmp_path):
  """traj=NPZ (episodes recorded elsewhere, as benchmarks/gpu_setup.sh's save_traj saves them) gives the filmstrip that
  run_dir= gives for the same episodes, pixel for pixel; a file without s_alpha, or traj with run_dir, is
  refused with one line (exit 2) and writes nothing."""
  from hrl_mjx.render import trajectory

  _, qpos, qvel, alpha, step = trajectory(trained, EPISODES)
  npz = tmp_path / "traj.npz"
  np.savez_compressed(npz, s_qpos=qpos, s_qvel=qvel, s_alpha=alpha, s_step=step)
  proc = cli("hrl_mjx.render", f"traj={npz}", f"width={W}", f"height={H}", f"strip_frames={STRIP}", "fps=25")
  assert f"{EPISODES} episodes of {LENGTH} steps" in proc.stdout
  drawn = np.asarray(Image.open(tmp_path / "traj_render" / "filmstrip.png").convert("RGB"))
  np.testing.assert_array_equal(drawn, np.asarray(Image.open(rendered[0] / "filmstrip.png").convert("RGB")))
  assert (tmp_path / "traj_render" / "episodes.mp4").stat().st_size > 0
  np.savez(tmp_path / "bad.npz", s_qpos=qpos, s_qvel=qvel)
  for args, says in (([f"traj={tmp_path / 'bad.npz'}"], "it has no s_alpha"),
                     ([f"traj={npz}", f"run_dir={trained}"], "traj and run_dir are both given")):
    proc = cli("hrl_mjx.render", *args, f"out={tmp_path / 'none'}", check=False)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and says in lines[0], proc.stderr
  assert not (tmp_path / "none").exists()
