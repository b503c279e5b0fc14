"""Motion profiles with analytic derivatives: carrier (base) motion and rate commands.

A :class:`Profile` is a sum of components over named channels. Each component
acts on one channel or on a set of channels of one kind, and gives position,
velocity and acceleration that are exactly consistent (analytic derivatives;
a cubic spline and its derivatives for a replayed recording). The components
(:data:`COMPONENTS`, by ``type`` :data:`COMPONENT_TYPES`, the registry of
:mod:`~gimbal_sim.profiles.registry`) live by family in
:mod:`~gimbal_sim.profiles.periodic` (constant, sine, multi-sine, square,
bumps, chirp), :mod:`~gimbal_sim.profiles.random_vibration`,
:mod:`~gimbal_sim.profiles.standards` (environments after published standards) and
:mod:`~gimbal_sim.profiles.replay` (CSV); :mod:`~gimbal_sim.profiles.base`
holds what they share and :class:`Profile`.

Channels and their kinds
------------------------

==========================  ======  ==========================  ==================
channels                    kind    "position" is               random-vibration
                                                                PSD describes
==========================  ======  ==========================  ==================
``x``, ``y``, ``z``         length  carrier displacement (m)    acceleration
``roll``, ``pitch``,        angle   carrier angle (rad)         angular rate
``yaw``
``azimuth``, ``elevation``  rate    commanded rate (rad/s)      the commanded rate
==========================  ======  ==========================  ==================

The carrier uses :data:`gimbal_sim.signals.CARRIER_CHANNELS`, rate commands
:data:`gimbal_sim.signals.AXES`; for a rate channel the profile's "velocity"
and "acceleration" are the first and second derivatives of the commanded rate.

Units at the edge
-----------------

Specs hold SI values. A TOML table or dict (see :func:`make_profile`) may give
a value in the channel's own SI unit under the plain key (``amplitude``) or in
a datasheet unit whose name is in the key; the factors are those of
:mod:`gimbal_sim.units`, which keys a channel kind allows is the spec's
(:attr:`~gimbal_sim.profiles.base.ChannelComponentSpec.unit_keys`):

=====================  =====================================================
key suffix             meaning
=====================  =====================================================
``_deg``               degrees, for angle channels (``amplitude_deg``) and
                       for waveform phases on any channel (``phase_deg``)
``_deg_per_s``         deg/s, for rate channels (``amplitude_deg_per_s``)
``psd_g2_per_hz``      acceleration PSD in g²/Hz (length channels; the only
                       PSD key there)
``psd_rad2_per_s2_per_hz``, ``psd_deg2_per_s2_per_hz``
                       rate PSD in (rad/s)²/Hz or (deg/s)²/Hz (angle and
                       rate channels)
=====================  =====================================================

Example::

    make_profile(
        [
            {"type": "sine", "channel": "pitch", "amplitude_deg": 2, "frequency_hz": 1},
            {"type": "random_vibration", "channel": "z",
             "frequency_hz": [5, 50, 200], "psd_g2_per_hz": [1e-4, 1e-3, 1e-4]},
        ],
        CARRIER_CHANNELS,
    )

Adding a waveform
-----------------

Write its spec and evaluator side by side in the module of its family (or a
new one): a frozen dataclass subclassing
:class:`~gimbal_sim.profiles.base.ChannelComponentSpec` with a ``type`` name,
the ``unit_keys`` of its fields that take units, its checks in
``__post_init__`` and a ``build()`` that returns its
:class:`~gimbal_sim.profiles.base.Component` (``evaluate``, and ``reset`` if
it draws at random). Then import the spec in
:mod:`~gimbal_sim.profiles.registry` and add it to :data:`COMPONENTS`, and
export it here; :func:`make_profile` and :data:`COMPONENT_TYPES` follow from
that tuple.
"""

from gimbal_sim.profiles.base import CHANNEL_KINDS, PSD_DERIVATIVE_ORDER, ComponentSpec, Profile
from gimbal_sim.profiles.periodic import (
    BumpsSpec,
    ChirpSpec,
    ConstantSpec,
    MultiSineSpec,
    SineSpec,
    SquareSpec,
)
from gimbal_sim.profiles.random_vibration import RandomVibrationSpec
from gimbal_sim.profiles.registry import (
    COMPONENT_TYPES,
    COMPONENTS,
    component_from_mapping,
    make_profile,
)
from gimbal_sim.profiles.replay import CsvReplaySpec
from gimbal_sim.profiles.standards import StandardVibrationSpec

__all__ = [
    "CHANNEL_KINDS",
    "COMPONENTS",
    "COMPONENT_TYPES",
    "PSD_DERIVATIVE_ORDER",
    "BumpsSpec",
    "ChirpSpec",
    "ComponentSpec",
    "ConstantSpec",
    "CsvReplaySpec",
    "MultiSineSpec",
    "Profile",
    "RandomVibrationSpec",
    "SineSpec",
    "SquareSpec",
    "StandardVibrationSpec",
    "component_from_mapping",
    "make_profile",
]
