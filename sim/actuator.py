"""A Dynamixel servo as a MuJoCo position actuator, derived from its firmware profile.

The servo's position loop is ``PWM = (P Gain / 128) · error_in_pulses``, clipped to
PWM Limit (885 = 100 % duty), and at 100 % duty a stalled motor gives the stall
torque.  Its back-EMF makes the torque fall linearly to zero at the no-load speed,
which is a viscous damping ``stall torque / no-load speed`` in the joint.  So a
profile gives all five numbers of a MuJoCo ``<position>`` actuator and its joint
(see ``sim/pan_tilt/README.md`` for the XM430-W350 values and what is left out):

======================  =====================================================  =========
parameter               derivation                                             unit
======================  =====================================================  =========
``kp``                  (P / 128) / 885 · stall torque · resolution / (2π)     N·m/rad
``force_limit``         stall torque · PWM Limit / 885                         N·m
``damping``             stall torque / no-load speed                           N·m·s/rad
``armature``            0.01 · (gear ratio / 353.5)²                           kg·m²
``frictionloss``        0.06 · stall torque / 4.1                              N·m
======================  =====================================================  =========

The armature and friction are the XM430-W350 figures (REFERENCE §4) scaled to other
models: reflected rotor inertia grows with the square of the gear ratio, gearbox
friction roughly with the torque rating.

Examples
--------
>>> from rigctl.profiles import load_profile
>>> p = ActuatorParams.from_profile(load_profile("XM430-W350"))
>>> round(p.kp, 3), p.force_limit, round(p.damping, 4)
(18.876, 4.1, 0.8511)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

from rigctl.errors import ProfileError, RigctlError
from rigctl.profiles import Profile

__all__ = ["ActuatorParams", "apply", "read", "PWM_FULL_SCALE", "GAIN_SCALE"]

#: PWM register value of 100 % duty.
PWM_FULL_SCALE = 885
#: Position P Gain register units per (PWM unit per pulse): K_P = value / 128.
GAIN_SCALE = 128
#: XM430-W350 reference values the armature and friction are scaled from.
_REF_GEAR_RATIO = 353.5
_REF_ARMATURE = 0.01  # kg m^2
_REF_STALL_TORQUE = 4.1  # N m
_REF_FRICTIONLOSS = 0.06  # N m


@dataclass(frozen=True)
class ActuatorParams:
    """MuJoCo position-actuator and joint parameters of one servo (SI units).

    Attributes
    ----------
    kp : float
        Position gain, N·m/rad: torque per radian of position error below saturation.
    force_limit : float
        Torque limit, N·m (``forcerange = ±force_limit``).
    damping : float
        Joint viscous damping, N·m·s/rad: the motor's back-EMF.
    armature : float
        Reflected rotor inertia added to the joint, kg·m².
    frictionloss : float
        Joint dry friction, N·m.
    """

    kp: float
    force_limit: float
    damping: float
    armature: float
    frictionloss: float

    @classmethod
    def from_profile(
        cls, profile: Profile, p_gain: int | None = None, pwm_limit: int | None = None
    ) -> ActuatorParams:
        """Derive the parameters from a servo firmware profile.

        Parameters
        ----------
        profile : Profile
            The servo model (:func:`rigctl.profiles.load_profile`).
        p_gain : int, optional
            Position P Gain register value; defaults to the register's factory default.
        pwm_limit : int, optional
            PWM Limit register value (885 = 100 %); defaults to the factory default.

        Returns
        -------
        ActuatorParams

        Raises
        ------
        ProfileError
            When a value is not given and the profile has no default for it.
        """
        p_gain = _register_default(profile, "Position P Gain") if p_gain is None else p_gain
        pwm_limit = _register_default(profile, "PWM Limit") if pwm_limit is None else pwm_limit
        stall = profile.stall_torque_nm
        pulses_per_rad = profile.resolution / (2.0 * math.pi)
        return cls(
            kp=(p_gain / GAIN_SCALE) / PWM_FULL_SCALE * stall * pulses_per_rad,
            force_limit=stall * pwm_limit / PWM_FULL_SCALE,
            damping=stall / profile.no_load_speed_rad_s,
            armature=_REF_ARMATURE * (profile.gear_ratio / _REF_GEAR_RATIO) ** 2,
            frictionloss=_REF_FRICTIONLOSS * stall / _REF_STALL_TORQUE,
        )


def _register_default(profile: Profile, name: str) -> int:
    default = profile.register(name).default
    if default is None:
        raise ProfileError(
            f"{profile.model}: register {name!r} has no default in {profile.source}",
            hint=f"pass {name!r} explicitly",
        )
    return default


def _ids(model: mujoco.MjModel, joint: str, actuator: str) -> tuple[int, int]:
    """(dof address, actuator id), checking that the actuator drives the joint."""
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator)
    if jid < 0 or aid < 0:
        missing = f"joint {joint!r}" if jid < 0 else f"actuator {actuator!r}"
        raise RigctlError(f"the MuJoCo model has no {missing}", hint="check the names in the model's XML")
    if model.actuator_trntype[aid] != mujoco.mjtTrn.mjTRN_JOINT or model.actuator_trnid[aid, 0] != jid:
        raise RigctlError(
            f"actuator {actuator!r} does not drive joint {joint!r}", hint="pair each actuator with its own joint"
        )
    return int(model.jnt_dofadr[jid]), aid


def apply(model: mujoco.MjModel, joint: str, actuator: str, params: ActuatorParams) -> None:
    """Write servo parameters into a compiled model, in place.

    Parameters
    ----------
    model : mujoco.MjModel
        Modified in place; data made from it stays valid.
    joint : str
        Name of the hinge joint the servo turns.
    actuator : str
        Name of the ``<position>`` actuator on that joint.
    params : ActuatorParams

    Raises
    ------
    RigctlError
        When a name is unknown or the actuator does not drive the joint.
    """
    dof, aid = _ids(model, joint, actuator)
    model.actuator_gainprm[aid, 0] = params.kp
    model.actuator_biasprm[aid, 1] = -params.kp  # position actuator: force = kp·ctrl − kp·q
    model.actuator_forcerange[aid] = (-params.force_limit, params.force_limit)
    model.actuator_forcelimited[aid] = 1
    model.dof_damping[dof] = params.damping
    model.dof_armature[dof] = params.armature
    model.dof_frictionloss[dof] = params.frictionloss


def read(model: mujoco.MjModel, joint: str, actuator: str) -> ActuatorParams:
    """The servo parameters a compiled model holds for one joint and its actuator.

    Parameters
    ----------
    model : mujoco.MjModel
    joint, actuator : str
        Names, as for :func:`apply`.

    Returns
    -------
    ActuatorParams
        ``force_limit`` is the upper end of the actuator's force range.
    """
    dof, aid = _ids(model, joint, actuator)
    return ActuatorParams(
        kp=float(model.actuator_gainprm[aid, 0]),
        force_limit=float(model.actuator_forcerange[aid, 1]),
        damping=float(model.dof_damping[dof]),
        armature=float(model.dof_armature[dof]),
        frictionloss=float(model.dof_frictionloss[dof]),
    )
