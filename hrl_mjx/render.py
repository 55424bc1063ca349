"""`python -m hrl_mjx.render run_dir=RUN_DIR`: deterministic evaluation episodes as pictures.
`python -m hrl_mjx.render traj=FILE.npz`: the same pictures of episodes recorded elsewhere (no JAX).

Writes OUT/filmstrip.png (one row of frames per episode) and OUT/episodes.mp4 (OUT/episodes.gif where
ffmpeg is missing), with t and alpha printed on every frame. The physics trajectory comes from
`trainer.evaluate(..., physics=True)`; mujoco.Renderer draws it from the CPU model (env.mj_model).
Headless OpenGL: see hrl_mjx/__init__.py (MUJOCO_GL) and the README's Rendering section.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
import sys
import warnings
from typing import Literal, Mapping, Optional

import hydra
from omegaconf import MISSING, DictConfig

from hrl_mjx import tasks
from hrl_mjx import cli
from hrl_mjx.cli import (CONFIG_DIR, UsageError, check_mujoco_gl, check_types, enable_compilation_cache,
                         fail, mute_other_threads, register_keys)
from hrl_mjx.evaluate import MAX_EPISODES
from hrl_mjx.runs import check_checkpoint, check_out_dir, check_run, load_run, saved_config
from hrl_mjx.tasks.grasp import SCENE  # the grasp scene, whose cameras `camera=` names (no JAX imported)
FREE_CAMERA = "free"  # MuJoCo's default free camera, looking at the whole model
MAX_SIZE = 4096
MAX_STRIP_PIXELS = 89_478_485  # Pillow's MAX_IMAGE_PIXELS: a larger filmstrip.png opens only with a warning


@dataclasses.dataclass(frozen=True)
class RenderKeys:
  """The keys of `python -m hrl_mjx.render` and their defaults (Hydra's config render_keys); `check_args` judges
  them."""

  run_dir: Optional[str] = MISSING  # a training run folder (holds config.yaml and checkpoints/)
  # Instead of run_dir: an .npz of recorded episodes (s_qpos, s_qvel, s_alpha [T, E, ...], trajectory()'s arrays, as
  # benchmarks/gpu_setup.sh's save_traj writes them on a GPU machine), every episode drawn here without JAX.
  traj: Optional[str] = None
  episodes: int = 2  # deterministic episodes, one row each in the filmstrip, one after the other in the video
  seed: int = 12345  # PRNG seed of the evaluation resets (the same default as evaluate: the same episodes)
  checkpoint: Literal["latest", "best"] = "latest"
  out: Optional[str] = None  # output folder; null: RUN_DIR/render (with traj: FILE_render/)
  # Video frames per second, in (0, 1000]: one frame per control step, so 50 is real time at env.ctrl_dt=0.02.
  fps: float = 50
  width: int = 320  # frame width in pixels: even, at most MAX_SIZE
  height: int = 240  # frame height in pixels: even, at most MAX_SIZE
  camera: str = "front"  # a camera of the run's scene (arm_claw.xml: front) or free (MuJoCo's default view)
  strip_frames: int = 8  # frames per episode in filmstrip.png, spread evenly from the first step to the last


register_keys("render_keys", RenderKeys)


class RenderError(RuntimeError):
  """No OpenGL context could be made; main() prints it as one line and exits with code 1."""


def camera_names(model) -> list[str]:
  return [model.camera(i).name for i in range(model.ncam)]


@functools.lru_cache(maxsize=8)
def _scene(path: str) -> tuple[tuple[str, ...], int, int]:
  """(cameras, nq, nv) of a scene file."""
  import mujoco

  model = mujoco.MjModel.from_xml_path(path)
  return tuple(camera_names(model)), model.nq, model.nv


def check_args(values: Mapping) -> RenderKeys:
  """The rendering's keys from `values` (RenderKeys' fields; those left out keep their defaults), every one checked
  before anything is built: UsageError naming the first bad key, its value and what is allowed. Reads the run's
  config.yaml and checkpoint (read-only), or the traj file, and the scene file; compiles and writes nothing."""
  known = [f.name for f in dataclasses.fields(RenderKeys)]
  unknown = sorted(str(k) for k in set(values) - set(known))
  if unknown:
    raise UsageError(f"unknown key {unknown[0]!r}: allowed keys are {', '.join(sorted(known))}")
  keys = RenderKeys(**values)
  if keys.traj is None and keys.run_dir == MISSING:
    raise UsageError("run_dir is missing: pass run_dir=RUN_DIR, a training run folder (or traj=FILE.npz)")
  if keys.traj is not None and keys.run_dir != MISSING:
    raise UsageError("traj and run_dir are both given: pass one (traj draws recorded episodes, run_dir plays a run)")
  check_types(keys)
  if not 1 <= keys.episodes <= MAX_EPISODES:
    raise UsageError(f"episodes={keys.episodes!r} is invalid: must be an integer in [1, {MAX_EPISODES}]")
  if not 0 <= keys.seed < 2**63:
    raise UsageError(f"seed={keys.seed!r} is invalid: must be an integer in [0, 2**63 - 1]")
  for key in ("width", "height"):  # H.264 with yuv420p needs even sizes
    if not (2 <= getattr(keys, key) <= MAX_SIZE and getattr(keys, key) % 2 == 0):
      raise UsageError(f"{key}={getattr(keys, key)!r} is invalid: must be an even integer in [2, {MAX_SIZE}]")
  if not 0 < keys.fps <= 1000:
    raise UsageError(f"fps={keys.fps!r} is invalid: must be a number in (0, 1000]")
  if keys.strip_frames < 1:
    raise UsageError(f"strip_frames={keys.strip_frames!r} is invalid: must be an integer > 0")
  check_mujoco_gl()
  if keys.traj is not None:
    cameras, nq, nv = _scene(SCENE)
    length, episodes = load_traj(keys.traj, nq, nv)[0].shape[:2]
    out = keys.out if keys.out is not None else os.path.splitext(keys.traj)[0] + "_render"
  else:
    check_run(keys.run_dir, keys.checkpoint)
    _, env_cfg, task = saved_config(keys.run_dir)
    cameras = _scene(tasks.get(task).scene or SCENE)[0]
    length, episodes = getattr(env_cfg, "episode_length", keys.strip_frames), keys.episodes
    out = keys.out if keys.out is not None else os.path.join(keys.run_dir, "render")
  if keys.camera not in cameras + (FREE_CAMERA,):
    raise UsageError(f"camera={keys.camera!r} is invalid: must be one of {', '.join(cameras + (FREE_CAMERA,))}")
  pixels = min(keys.strip_frames, length) * keys.width * episodes * keys.height
  if pixels > MAX_STRIP_PIXELS:
    raise UsageError(f"strip_frames={keys.strip_frames}, width={keys.width}, episodes={episodes} and "
                     f"height={keys.height} are invalid together: the filmstrip would have {pixels:,} pixels, at most "
                     f"{MAX_STRIP_PIXELS:,}")
  check_out_dir("out", out)
  if keys.traj is None:
    check_checkpoint(keys.run_dir, keys.checkpoint)
  return keys


def _renderer(model, width: int, height: int):
  """mujoco.Renderer on a copy of `model` whose offscreen buffer fits width x height."""
  import mujoco

  model = copy.deepcopy(model)
  model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
  model.vis.global_.offheight = max(model.vis.global_.offheight, height)
  try:
    return model, mujoco.Renderer(model, height=height, width=width)
  except Exception as e:  # mujoco raises several kinds, all meaning: no OpenGL context
    first = (str(e).strip().splitlines() or [type(e).__name__])[0]
    wanted = os.environ.get("MUJOCO_GL", "unset")
    used = getattr(getattr(mujoco, "GLContext", None), "__module__", "mujoco.none").rsplit(".", 1)[-1]
    late = (f"MuJoCo was imported before hrl_mjx chose MUJOCO_GL={wanted} and uses {used}: import hrl_mjx "
            "first, or set MUJOCO_GL before Python starts; " if used != wanted else "")
    raise RenderError(f"no OpenGL context for MuJoCo (MUJOCO_GL={wanted}): {first}; {late}headless rendering needs "
                      "EGL (Debian: libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6, then MUJOCO_GL=osmesa), "
                      "see the README") from None


def _font(height: int):
  from PIL import ImageFont

  try:
    return ImageFont.load_default(size=max(10, height // 18))
  except TypeError:  # Pillow < 10.1: a fixed bitmap font
    return ImageFont.load_default()


def annotate(frame, text: str, font):
  """The frame (H, W, 3 uint8) with `text` on a dark band at its top-left."""
  import numpy as np
  from PIL import Image, ImageDraw

  img = Image.fromarray(frame)
  draw = ImageDraw.Draw(img)
  _, _, right, bottom = draw.textbbox((4, 3), text, font=font)
  draw.rectangle((0, 0, right + 4, bottom + 3), fill=(0, 0, 0))
  draw.text((4, 3), text, fill=(255, 255, 255), font=font)
  return np.asarray(img)


def strip_indices(length: int, count: int) -> list[int]:
  """`count` steps spread evenly over an episode of `length` steps, first and last included."""
  import numpy as np

  return sorted(set(np.linspace(0, length - 1, min(count, length)).round().astype(int).tolist()))


class _VideoWriter:
  """H.264 MP4 through imageio-ffmpeg; an animated GIF (Pillow) where ffmpeg is missing."""

  def __init__(self, out: str, fps: float):
    self.fps = fps
    self._gif = []
    try:
      import imageio.v2 as imageio
      import imageio_ffmpeg

      imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
      self.path = os.path.join(out, "episodes.gif")
      self._writer = None
    else:
      self.path = os.path.join(out, "episodes.mp4")
      self._writer = imageio.get_writer(self.path, fps=fps, codec="libx264", pixelformat="yuv420p",
                                        macro_block_size=2, quality=7)

  def append(self, frame):
    if self._writer is not None:
      # The first frame starts ffmpeg, a fork followed at once by an exec: not the fork JAX warns about.
      with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
        self._writer.append_data(frame)
    else:
      self._gif.append(frame)

  def close(self):
    if self._writer is not None:
      self._writer.close()
      return
    from PIL import Image

    frames = [Image.fromarray(f) for f in self._gif]
    frames[0].save(self.path, save_all=True, append_images=frames[1:], duration=round(1000 / self.fps), loop=0)


def frames(model, qpos, qvel=None, width: int = 320, height: int = 240, camera: str = "front", mocap_pos=None):
  """Yield one RGB frame ([height, width, 3] uint8) per state: qpos [N, nq] (and qvel [N, nv], and the mocap
  bodies' positions [N, nmocap, 3], such as a task's target) of `model`, a mujoco.MjModel such as
  GraspEnv.mj_model. Works for any states, e.g. fresh resets of a new scene."""
  import mujoco

  model, renderer = _renderer(model, width, height)
  data = mujoco.MjData(model)
  try:
    for i in range(len(qpos)):
      data.qpos[:] = qpos[i]
      if qvel is not None:
        data.qvel[:] = qvel[i]
      if mocap_pos is not None:
        data.mocap_pos[:] = mocap_pos[i]
      mujoco.mj_forward(model, data)
      renderer.update_scene(data, camera=-1 if camera == FREE_CAMERA else camera)
      yield renderer.render()
  finally:
    renderer.close()


def trajectory(run_dir: str, episodes: int = 2, seed: int = 12345, checkpoint: str = "latest", with_mocap: bool = False):
  """Deterministic episodes of the run's policy: (env, qpos [T, E, nq], qvel [T, E, nv], alpha [T, E], step). With
  with_mocap, also the mocap bodies' positions (a task's target; [T, E, nmocap, 3], None where there is none), and
  over K > 2 sub-tasks the weights [T, E, K] in alpha's place."""
  import jax
  import numpy as np

  trainer, state, step = load_run(run_dir, checkpoint)
  wb, _ = jax.jit(trainer.evaluate, static_argnums=(2, 3))(state, jax.random.PRNGKey(seed), episodes, True)
  wb = jax.device_get(wb)
  mocap = np.asarray(wb.info["mocap_pos"]) if "mocap_pos" in wb.info else None
  weights = np.asarray(wb.weights)
  alpha = weights if with_mocap and weights.shape[-1] > 2 else np.asarray(wb.alpha)
  out = (trainer.env, np.asarray(wb.info["qpos"]), np.asarray(wb.info["qvel"]), alpha, int(step))
  return out + (mocap,) if with_mocap else out


def render(run_dir: str, episodes: int = 2, seed: int = 12345, checkpoint: str = "latest", out: str | None = None,
           fps: float = 50, width: int = 320, height: int = 240, camera: str = "front", strip_frames: int = 8) -> dict:
  """Render `episodes` deterministic episodes; returns {"filmstrip", "video", "frames", "episode_length", "step"}.

  Frame t shows the state after step t (as in eval/alpha_trace.csv) and the alpha that step used, unless alpha
  pays nothing in the run (flat PPO on the task reward evaluates with a stand-in 0.5: runs.pays_alpha).
  """
  check_args({"run_dir": run_dir, "episodes": episodes, "seed": seed, "checkpoint": checkpoint, "out": out, "fps": fps,
              "width": width, "height": height, "camera": camera, "strip_frames": strip_frames})
  out = out if out is not None else os.path.join(run_dir, "render")
  enable_compilation_cache()

  import mujoco

  # An OpenGL failure shows now, before minutes of compiling.
  _renderer(mujoco.MjModel.from_xml_path(SCENE), width, height)[1].close()
  from hrl_mjx.runs import pays_alpha

  env, qpos, qvel, alpha, step, mocap = trajectory(run_dir, episodes, seed, checkpoint, with_mocap=True)
  alpha = alpha if pays_alpha(run_dir) else None
  return write_media(env.mj_model, qpos, qvel, alpha, out, fps, width, height, camera, strip_frames,
                     mocap) | {"step": step}


def write_media(model, qpos, qvel, alpha, out: str, fps: float = 50, width: int = 320, height: int = 240,
                camera: str = "front", strip_frames: int = 8, mocap_pos=None) -> dict:
  """OUT/filmstrip.png (one row per episode) and OUT/episodes.mp4 (or .gif) of recorded episodes:
  qpos [T, E, nq], qvel [T, E, nv] and alpha [T, E] (None: no alpha printed), as `trajectory` returns them (or
  as saved from a machine without a display; over K > 2 sub-tasks the weights [T, E, K] in alpha's place, printed
  as w=w1/w2/...), and mocap_pos [T, E, nmocap, 3] where the scene has a target; returns {"filmstrip", "video",
  "frames", "episode_length"}."""
  from PIL import Image

  length, episodes = qpos.shape[:2]
  font = _font(height)
  picks = strip_indices(length, strip_frames)
  strip = Image.new("RGB", (len(picks) * width, episodes * height))
  os.makedirs(out, exist_ok=True)
  video = _VideoWriter(out, fps)
  try:
    for e in range(episodes):
      mocap = None if mocap_pos is None else mocap_pos[:, e]
      for t, frame in enumerate(frames(model, qpos[:, e], qvel[:, e], width, height, camera, mocap)):
        if alpha is None:
          shown = ""
        elif alpha.ndim == 3:
          shown = "w=" + "/".join(f"{w:.2f}" for w in alpha[t, e])
        else:
          shown = f"alpha={alpha[t, e]:.2f}"
        video.append(annotate(frame, f"episode {e}  t={t}  {shown}".rstrip(), font))
        if t in picks:
          strip.paste(Image.fromarray(annotate(frame, f"t={t} {shown}".rstrip(), font)),
                      (picks.index(t) * width, e * height))
  finally:
    video.close()
  filmstrip = os.path.join(out, "filmstrip.png")
  strip.save(filmstrip)
  return {"filmstrip": filmstrip, "video": video.path, "frames": episodes * length, "episode_length": length}


TRAJ_KEYS = ("s_qpos", "s_qvel", "s_alpha")  # trajectory()'s arrays, as benchmarks/gpu_setup.sh's save_traj saves them


def load_traj(path: str, nq: int, nv: int):
  """(qpos [T, E, nq], qvel [T, E, nv], alpha [T, E]) of a recorded-episodes .npz; UsageError naming traj
  where it is missing, unreadable or of another model."""
  import numpy as np

  try:
    with np.load(path) as z:  # a .npy gives an array, no archive: `with` refuses it
      arrays = {k: np.asarray(z[k]) for k in TRAJ_KEYS if k in z.files}
  except Exception as e:  # a missing file, no zip (or a truncated one), pickled objects
    raise UsageError(f"traj={path!r} is invalid: not a readable .npz ({type(e).__name__})") from None
  missing = [k for k in TRAJ_KEYS if k not in arrays]
  if missing:
    raise UsageError(f"traj={path!r} is invalid: it has no {missing[0]} (needs {', '.join(TRAJ_KEYS)})")
  qpos, qvel, alpha = (arrays[k] for k in TRAJ_KEYS)
  if qpos.ndim != 3 or qpos.shape[2] != nq or qvel.shape != qpos.shape[:2] + (nv,) or alpha.shape != qpos.shape[:2] \
      or 0 in qpos.shape:
    raise UsageError(f"traj={path!r} is invalid: s_qpos {qpos.shape}, s_qvel {qvel.shape}, s_alpha {alpha.shape}; "
                     f"the scene needs [T, E, {nq}], [T, E, {nv}] and [T, E], T and E > 0")
  bad = next((k for k, a in zip(TRAJ_KEYS, (qpos, qvel, alpha)) if a.dtype.kind not in "biuf"), None)
  if bad:
    raise UsageError(f"traj={path!r} is invalid: its {bad} holds {arrays[bad].dtype}, not numbers")
  return qpos, qvel, alpha


def render_traj(traj: str, out: str | None = None, fps: float = 50, width: int = 320, height: int = 240,
                camera: str = "front", strip_frames: int = 8) -> dict:
  """write_media of every episode in `traj`, an .npz of recorded episodes (s_qpos [T, E, nq], s_qvel [T, E, nv],
  s_alpha [T, E], as save_traj writes on a GPU machine), drawn with the scene file's model; out defaults to
  the file's name without .npz plus _render."""
  check_args({"traj": traj, "out": out, "fps": fps, "width": width, "height": height, "camera": camera,
              "strip_frames": strip_frames})
  out = out if out is not None else os.path.splitext(traj)[0] + "_render"
  import mujoco

  model = mujoco.MjModel.from_xml_path(SCENE)
  qpos, qvel, alpha = load_traj(traj, model.nq, model.nv)
  return write_media(model, qpos, qvel, alpha, out, fps, width, height, camera, strip_frames)


def prevalidate(argv: list[str]) -> None:
  """Check the whole command line (each job of a multirun) before Hydra starts (cli.prevalidate)."""
  cli.prevalidate(argv, "render", check_args)


@hydra.main(config_path=CONFIG_DIR, config_name="render", version_base=None)
def main(cfg: DictConfig) -> None:
  try:
    if cfg.traj is not None:
      r = render_traj(cfg.traj, cfg.out, cfg.fps, cfg.width, cfg.height, cfg.camera, cfg.strip_frames)
      print(f"{r['frames']} frames ({r['frames'] // r['episode_length']} episodes of {r['episode_length']} steps from {cfg.traj}):")
      print(f"wrote {r['filmstrip']} and {r['video']}")
      return
    from hrl_mjx.checkpoint import CheckpointError  # imports JAX, which traj= does without

    try:
      r = render(cfg.run_dir, cfg.episodes, cfg.seed, cfg.checkpoint, cfg.out, cfg.fps, cfg.width, cfg.height,
                 cfg.camera, cfg.strip_frames)
    except CheckpointError as e:  # a checkpoint of another config than config.yaml's
      raise UsageError(str(e)) from None
  except UsageError as e:
    fail(e, 2)
  except RenderError as e:
    fail(e, 1)
  print(f"{r['frames']} frames ({cfg.episodes} episodes of {r['episode_length']} steps, checkpoint step {r['step']}):")
  print(f"wrote {r['filmstrip']} and {r['video']}")


if __name__ == "__main__":
  mute_other_threads()
  prevalidate(sys.argv[1:])
  main()
