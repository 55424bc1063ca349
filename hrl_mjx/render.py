"""`python -m hrl_mjx.render run_dir=RUN_DIR`: deterministic evaluation episodes as pictures.
`python -m hrl_mjx.render traj=FILE.npz`: the same pictures of episodes recorded elsewhere (no JAX).

Writes OUT/filmstrip.png (one row of frames per episode) and OUT/episodes.mp4 (OUT/episodes.gif where
ffmpeg is missing), with t and alpha printed on every frame. The physics trajectory comes from
`trainer.evaluate(..., physics=True)`; mujoco.Renderer draws it from the CPU model (env.mj_model).
Headless OpenGL: see hrl_mjx/__init__.py (MUJOCO_GL) and the README's Rendering section.
"""

from __future__ import annotations

import copy
import os
import sys
import warnings

import hydra
from omegaconf import DictConfig, OmegaConf

from hrl_mjx.cli import CONFIG_DIR, UsageError, enable_compilation_cache
from hrl_mjx.config import is_int, is_number
from hrl_mjx.runs import check_run, load_run
from hrl_mjx.tasks.grasp import SCENE  # the grasp scene, whose cameras `camera=` names (no JAX imported)
FREE_CAMERA = "free"  # MuJoCo's default free camera, looking at the whole model
MAX_SIZE = 4096


class RenderError(RuntimeError):
  """No OpenGL context could be made; main() prints it as one line and exits with code 1."""


def camera_names(model) -> list[str]:
  return [model.camera(i).name for i in range(model.ncam)]


def check_args(run_dir: str | None, episodes: int, seed: int, checkpoint: str, fps: float, width: int, height: int,
               camera: str, strip_frames: int, out: str | None) -> None:
  """UsageError naming the first bad argument; reads only the run folder's listing (none for run_dir=None)
  and the scene file."""
  def positive_int(key, value, top=None):
    if not is_int(value) or value <= 0 or (top and value > top):
      raise UsageError(f"{key}={value!r} is invalid: must be an integer in [1, {top}]" if top else
                       f"{key}={value!r} is invalid: must be an integer > 0")

  positive_int("episodes", episodes)
  positive_int("strip_frames", strip_frames)
  if not is_int(seed) or seed < 0:
    raise UsageError(f"seed={seed!r} is invalid: must be an integer >= 0")
  for key, value in (("width", width), ("height", height)):
    positive_int(key, value, MAX_SIZE)
    if value % 2:  # H.264 with yuv420p needs even sizes
      raise UsageError(f"{key}={value!r} is invalid: must be an even integer in [2, {MAX_SIZE}]")
  if not is_number(fps) or not 0 < fps <= 1000:
    raise UsageError(f"fps={fps!r} is invalid: must be a number in (0, 1000]")
  if out is not None and os.path.exists(out) and not os.path.isdir(out):
    raise UsageError(f"out={out!r} is invalid: it is a file, must be a folder (or not exist yet)")
  if run_dir is not None:
    check_run(run_dir, checkpoint)
  import mujoco

  names = camera_names(mujoco.MjModel.from_xml_path(SCENE))
  if camera not in names + [FREE_CAMERA]:
    raise UsageError(f"camera={camera!r} is invalid: must be one of {', '.join(names + [FREE_CAMERA])}")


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
  out = out if out is not None else os.path.join(run_dir, "render")
  check_args(run_dir, episodes, seed, checkpoint, fps, width, height, camera, strip_frames, out)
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
    with np.load(path) as z:
      arrays = {k: np.asarray(z[k]) for k in TRAJ_KEYS if k in z.files}
  except (OSError, ValueError) as e:
    raise UsageError(f"traj={path!r} is invalid: not a readable .npz ({type(e).__name__})") from None
  missing = [k for k in TRAJ_KEYS if k not in arrays]
  if missing:
    raise UsageError(f"traj={path!r} is invalid: it has no {missing[0]} (needs {', '.join(TRAJ_KEYS)})")
  qpos, qvel, alpha = (arrays[k] for k in TRAJ_KEYS)
  if qpos.ndim != 3 or qpos.shape[2] != nq or qvel.shape != qpos.shape[:2] + (nv,) or alpha.shape != qpos.shape[:2]:
    raise UsageError(f"traj={path!r} is invalid: s_qpos {qpos.shape}, s_qvel {qvel.shape}, s_alpha {alpha.shape}; "
                     f"the scene needs [T, E, {nq}], [T, E, {nv}] and [T, E]")
  return qpos, qvel, alpha


def render_traj(traj: str, out: str | None = None, fps: float = 50, width: int = 320, height: int = 240,
                camera: str = "front", strip_frames: int = 8) -> dict:
  """write_media of every episode in `traj`, an .npz of recorded episodes (s_qpos [T, E, nq], s_qvel [T, E, nv],
  s_alpha [T, E], as save_traj writes on a GPU machine), drawn with the scene file's model; out defaults to
  the file's name without .npz plus _render."""
  out = out if out is not None else os.path.splitext(traj)[0] + "_render"
  check_args(None, 1, 0, "latest", fps, width, height, camera, strip_frames, out)
  import mujoco

  model = mujoco.MjModel.from_xml_path(SCENE)
  qpos, qvel, alpha = load_traj(traj, model.nq, model.nv)
  return write_media(model, qpos, qvel, alpha, out, fps, width, height, camera, strip_frames)


def prevalidate(argv: list[str]) -> None:
  """A mistyped key or bad override syntax: one line and exit code 2, before Hydra prints its own."""
  from hydra import compose, initialize_config_dir

  overrides = [a for a in argv if "=" in a and not a.startswith(("-", "hydra"))]
  try:
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
      base = compose("render")
      for key in (o.split("=", 1)[0] for o in overrides):
        if not key.startswith(("+", "~")) and key not in base.keys():  # `in base` is False for run_dir=???
          raise UsageError(f"unknown key {key!r}: allowed keys are {', '.join(sorted(str(k) for k in base))}")
      compose("render", overrides=overrides)
  except Exception as e:
    print(f"error: {str(e).strip().splitlines()[0]}", file=sys.stderr)
    sys.exit(2)


@hydra.main(config_path=CONFIG_DIR, config_name="render", version_base=None)
def main(cfg: DictConfig) -> None:
  try:
    if cfg.traj is not None:
      if not OmegaConf.is_missing(cfg, "run_dir"):
        raise UsageError("traj and run_dir are both given: pass one (traj draws recorded episodes, run_dir plays a run)")
      r = render_traj(cfg.traj, cfg.out, cfg.fps, cfg.width, cfg.height, cfg.camera, cfg.strip_frames)
      print(f"{r['frames']} frames ({r['frames'] // r['episode_length']} episodes of {r['episode_length']} steps from {cfg.traj}):")
      print(f"wrote {r['filmstrip']} and {r['video']}")
      return
    if OmegaConf.is_missing(cfg, "run_dir"):
      raise UsageError("run_dir is missing: pass run_dir=RUN_DIR, a training run folder (or traj=FILE.npz)")
    r = render(cfg.run_dir, cfg.episodes, cfg.seed, cfg.checkpoint, cfg.out, cfg.fps, cfg.width, cfg.height,
               cfg.camera, cfg.strip_frames)
  except UsageError as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(2)
  except RenderError as e:
    print(f"error: {e}", file=sys.stderr)
    sys.exit(1)
  print(f"{r['frames']} frames ({cfg.episodes} episodes of {r['episode_length']} steps, checkpoint step {r['step']}):")
  print(f"wrote {r['filmstrip']} and {r['video']}")


if __name__ == "__main__":
  prevalidate(sys.argv[1:])
  main()
