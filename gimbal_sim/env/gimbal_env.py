"""``GimbalEnv``: one stabilized gimbal on a moving carrier, as a Gymnasium environment."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from gimbal_sim.env.rendering import VIDEO_FPS, frame_interval, has_display
from gimbal_sim.env.task import build_environment
from gimbal_sim.validation import SpecError


class GimbalEnv(gym.Env):
    """A two-axis, two-frame stabilized gimbal with MEMS sensors, a filter and a rate loop.

    ## Description

    A camera payload on an elevation (pitch) frame inside an azimuth (yaw)
    frame, on a carrier that sways, vibrates or manoeuvres as the scenario
    says (``envs/*.toml``). A simulated MEMS gyro and two pairs of linear
    accelerometers, with Allan-calibrated noise and drift, feed a filter (the
    information-fusion Kalman filter of Guo & Hong, Sensors 2019, unless the
    scenario says otherwise) and a PI rate controller that drives the motors.
    The task is to keep the line of sight still in inertial space (or on the
    scenario's rate reference) against the carrier's motion, bearing friction,
    cable stiffness, mass imbalance and sensor noise. MuJoCo integrates the
    physics at 1 kHz; one ``step`` is one control tick (1 ms by default), or
    ``action_repeat`` ticks with the action held.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``, (azimuth, elevation). Values outside
    [−1, 1] are clipped (and counted in ``info``); NaN or ±inf is refused
    with a :class:`~gimbal_sim.validation.SpecError` and changes nothing.

    | mode | action ±1 means | the controller |
    |------|-----------------|----------------|
    | ``"rate"`` (default) | ± ``max_rate`` (rad/s) added to the | closes the loop; action 0 |
    |                      | scenario's rate command             | runs the scenario as is   |
    | ``"torque"``         | ± the motor's torque limit (N·m)    | replaced by the agent (the|
    |                      |                                     | filter still runs)        |

    A rate action acts through the controller from the next tick (one sample
    of computational delay, as a sampled servo); a torque acts at once.

    ## Observation Space

    ``Box(-high, high, (15,), float32)``, SI units, only what a real
    controller could see, in fields of an element per axis (azimuth, elevation;
    the bounds come from the sensors' ranges). ``env.unwrapped.observation_structure``
    maps each field to its slice, as Gymnasium's MuJoCo v5 environments do
    (``obs[structure["encoder"]]``), and ``observation_names`` names each element
    (``"encoder_azimuth"``, ...); both, and this table, come from the one table of
    :data:`gimbal_sim.env.observation.OBSERVATION_FIELDS`:

    | idx | field | observation | unit | bound (±) |
    |---|---|---|---|---|
    | 0–1 | ``estimated_rate`` | the filter's rate estimate | rad/s | gyro range |
    | 2–3 | ``gyro_rate`` | raw gyro rate: az IMU z, el IMU y | rad/s | gyro range |
    | 4 | ``pair_angle`` | elevation accelerometer pair's angle | rad | π/2 |
    | 5–6 | ``pair_angular_acceleration`` | accelerometer pair's α | rad/s² | accel. range / d |
    | 7–8 | ``encoder`` | encoder angle | rad | 2π az (winds), el's stop |
    | 9–10 | ``rate_command`` | rate command | rad/s | gyro range |
    | 11–12 | ``gyro_drift_estimate`` | the filter's drift estimate, or 0 | rad/s | gyro range |
    | 13–14 | ``previous_action`` | previous action | 1 | 1 |

    Ground truth is never observed; it is in ``info``.

    ## Rewards

    Per control tick, minus the weighted mean squares (over the two axes) of
    three errors, each over its scale (:class:`~gimbal_sim.scenario.task_spec.TaskSpec`,
    the scenario's ``[env]`` table):

    | term | error | scale (default) | weight (default) |
    |------|-------|-----------------|------------------|
    | rate | line-of-sight rate − reference (rad/s) | ``rate_scale`` (1 °/s) | 1 |
    | pointing | its integral since the reset (rad) | ``angle_scale`` (0.1°) | 1 |
    | effort | delivered torque (N·m) | the torque limit | 0.01 |

    (weights ``rate_weight``, ``angle_weight``, ``effort_weight``)

    r = −Σ_terms w · ½ Σ_axes (error / scale)²: a well-stabilized tick is
    worth nearly 0, a tick with every error at its scale −(w_rate + w_pointing)
    (−2 by default). A step of ``action_repeat`` ticks earns the mean of their
    rewards, so the scale does not depend on the repeat. A diverged gimbal's
    last reward is 0. Per tick over whole episodes (seeds 100–103):

    | scenario | policy | reward per tick |
    |----------|--------|-----------------|
    | Sway | zero action (the PI) | −4.1 (−3.8 of it pointing, see below) |
    | Sway | uniform random actions | −35 |
    | TorqueStabilize (rate mode) | PI; PI + DOB | −1.6; −1.3 |
    | TorqueStabilize (torque mode) | zero torque; uniform random | −136; −3e4 (to the stop) |

    On ``Sway`` most of the PI's cost is the azimuth pointing error: the
    gyro's bias, which no rate loop sees, drifts the line of sight.
    Returns scale with the episode length (5000 ticks for ``Sway``): for
    reinforcement learning hold each action for several ticks
    (``action_repeat=10``: a 100 Hz policy over the 1 kHz loop, 500 steps an
    episode) and wrap the vector environment in SB3's ``VecMonitor`` (episode
    statistics, ``ep_rew_mean``) and ``VecNormalize`` (running scales of the
    observations, whose units differ by orders of magnitude, and of the
    rewards); see the README's PPO example.

    ## Starting State

    The carrier starts on its profile at t = 0 and the gimbal at zero angles
    with the joint rates that cancel the carrier's rotation (a stabilized
    start); the sensors' turn-on biases, noise and the carrier's random
    phases are drawn from ``np_random``. ``reset`` runs the first control
    tick (the sensors' first sample) with zero action, and observes it.

    ``reset(options={"controller_parameters": {"kp_azimuth": 1.2, ...}})``
    sets the controller's tunable parameters (its ``tunable_parameters()``,
    e.g. ``kp_azimuth``, ``ki_elevation``) after the stages' reset and before
    that first tick, so the whole episode runs with them (a vector
    environment takes a number or one value per gimbal). Other keys, names
    outside the controller's tunables and values outside their bounds are
    refused before anything changes.

    ## Episode End

    Terminated when the elevation comes within 1° of its mechanical stop
    (``info["at_stop"]``) or the physics diverges (``info["diverged"]``).
    Truncated at the registered ``max_episode_steps`` (the scenario's
    ``duration`` × ``control_rate``).

    ## Info

    ``time`` (s), ``los_rate`` (true inertial rate about each axis, rad/s),
    ``reference`` (rad/s), ``los_rate_error`` (rad/s), ``pointing_error``
    (rad), ``carrier_position`` and ``carrier_velocity`` (6 each, m and
    rad), ``motor_torque`` (delivered, N·m), ``gyro_bias`` (the gyro's true
    bias, rad/s, 3), ``diverged``, ``at_stop``, ``action_clipped`` and
    ``clipped_steps``: the same keys after ``reset`` and every ``step``.
    The info is a ``dict`` whose values are made when it is first read
    (:class:`~gimbal_sim.env.info.RowInfo`), from a copy of the step's truth
    taken at the step: reading it later gives that step's values, and a step
    whose info is not read costs nothing for it.

    ## Arguments

    ``gymnasium.make("gimbal_sim/Sway-v0", **kwargs)``, or
    ``gymnasium.make("gimbal_sim/Gimbal-v0", scenario="my.toml")``:

    | argument | default | meaning |
    |----------|---------|---------|
    | ``scenario`` | the id's | a shipped scenario name or a TOML path |
    | ``sensors`` | scenario's | a preset, table, spec or stage (:mod:`gimbal_sim.plugins`) |
    | ``filter`` | scenario's | a name, table, class, dotted path or instance |
    | ``controller`` | scenario's | the same, for the rate controller |
    | ``carrier`` | scenario's | the disturbance: component tables or a profile stage |
    | ``command`` | scenario's | the rate reference, likewise |
    | ``control_rate`` | scenario's | Hz, a whole fraction of the physics rate |
    | ``fused`` | scenario's | compiled ticks (:class:`~gimbal_sim.loop.LoopSpec`) |
    | ``action_mode``, ``max_rate`` | ``[env]`` | see Action Space |
    | ``action_repeat`` | ``[env]`` (1) | control ticks per step, the action held |
    | ``rate_weight``, ``angle_weight``, | ``[env]`` | see Rewards and |
    | ``effort_weight``, ``rate_scale``, | | :class:`~gimbal_sim.scenario.task_spec.TaskSpec` |
    | ``angle_scale`` | | |
    | ``info_metrics`` | ``[env]`` (none) | ``("jitter",)``: ``info["los_jitter_urad"]`` |
    |                  |                  | (2,) µrad, the last 10 ms window's jitter |
    | ``render_mode`` | None | ``"rgb_array"``, ``"rgb_array_list"``, or ``"human"`` |
    |                 |      | where a display exists (see Rendering) |

    With ``action_repeat`` > 1 give ``gymnasium.make`` the episode length in
    steps (``max_episode_steps``): the id's is in control ticks.

    ## Rendering

    ``metadata["render_fps"]`` is a video rate, 50 frames per second at a
    1 kHz step (a frame every ``render_every`` = 20 steps: frame skipping, as
    ``gimbal-sim run --video`` records). ``"rgb_array"`` renders the frame of
    the present step on each ``render()`` call; ``"rgb_array_list"`` keeps a
    frame at the reset and every ``render_every``-th step, and ``render()``
    returns those since the last call, so Gymnasium's ``RecordVideo`` writes a
    video that plays in real time (it warns about the steps without a new
    frame); ``"human"`` updates MuJoCo's viewer at that rate. ``render()``
    without a render mode warns and returns None.

    ## Version History

    * v0: first release.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array", "rgb_array_list", "human"],
        "render_fps": VIDEO_FPS,
    }
    """Per instance, ``render_fps`` is the video rate of a frame every ``render_every``
    steps (50 at 1 kHz; see Rendering), and "human" is offered only where a display exists."""

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        # the time limit is gymnasium.make's TimeLimit wrapper, not the setup's
        setup = build_environment(1, None, kwargs)
        self._task, self.scenario = setup.task, setup.scenario
        self.observation_space = setup.single_observation_space
        self.action_space = setup.single_action_space
        self.observation_names = setup.observation_names
        """The name of each observation element (see Observation Space)."""
        self.observation_structure = setup.observation_structure
        """Observation field name → its slice of the observation, as Gymnasium's MuJoCo v5
        environments give theirs (``obs[env.observation_structure["encoder"]]``)."""
        modes = ["rgb_array", "rgb_array_list"] + (["human"] if has_display() else [])
        step_rate = 1.0 / self._task.step_period
        self.render_every = frame_interval(step_rate)
        """Steps between the frames of a real-time video (``render_fps`` = step rate / this)."""
        self.metadata = {"render_modes": modes, "render_fps": step_rate / self.render_every}
        if render_mode is not None and render_mode not in modes:
            raise SpecError(
                f"render_mode = {render_mode!r} is not available here; allowed: "
                f'{", ".join(map(repr, modes))} ("human" needs a display)'
            )
        self.render_mode = render_mode
        self._renderer = None
        self._viewer = None
        self._frames: list[np.ndarray] = []
        self._steps = 0

    @property
    def loop(self):
        """The underlying :class:`~gimbal_sim.loop.ClosedLoop` (batch 1)."""
        return self._task.loop

    @property
    def dt(self) -> float:
        """Simulated time per step (s): the control period × ``action_repeat``."""
        return self._task.step_period

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        parameters = self._task.reset_parameters(options)
        super().reset(seed=seed)
        self._task.reset([self.np_random], parameters=parameters)
        tick = self._task.tick(np.zeros((1, 2)))
        obs, _, _, info = self._task.outcome(tick, np.zeros(1, dtype=bool))
        self._steps = 0
        self._frames = []
        self._render_frame()
        return obs[0], info.row(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        clipped_action, clipped = self._task.check_action(action)
        obs, reward, terminated, info = self._task.step(clipped_action, clipped)
        self._steps += 1
        self._render_frame()
        return obs[0], reward.item(), terminated.item(), False, info.row(0)

    # -- rendering ----------------------------------------------------------------------
    def render(self) -> np.ndarray | list[np.ndarray] | None:
        """The frame now (``"rgb_array"``), the frames since the last ``reset`` or
        ``render`` (``"rgb_array_list"``), or None (``"human"``: the viewer follows the
        steps by itself; no render mode: warns, as Gymnasium's environments do)."""
        if self.render_mode == "rgb_array":
            return self._frame()
        if self.render_mode == "rgb_array_list":
            frames, self._frames = self._frames, []
            return frames
        if self.render_mode is None:
            name = self.spec.id if self.spec is not None else "gimbal_sim/Sway-v0"
            gym.logger.warn(
                "You are calling render method without specifying any render mode. You can "
                f'specify the render_mode at initialization, e.g. gym.make("{name}", '
                'render_mode="rgb_array")'
            )
        return None

    def _frame(self) -> np.ndarray:
        from gimbal_sim.env.rendering import make_renderer, render_rgb

        if self._renderer is None:
            self._renderer = make_renderer(self.loop.plant.model)
        return render_rgb(self._renderer, self.loop.plant, 0)

    def _render_frame(self) -> None:
        """After the reset and every ``render_every``-th step (frame skipping, for a
        video rate): keep a frame (``"rgb_array_list"``) or update the viewer."""
        if self._steps % self.render_every:
            return
        if self.render_mode == "rgb_array_list":
            self._frames.append(self._frame())
        elif self.render_mode == "human":
            from gimbal_sim.env.rendering import sync_viewer

            self._viewer = sync_viewer(self._viewer, self.loop.plant, 0)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
