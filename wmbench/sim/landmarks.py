"""The one fixed landmark map shared by every observer, condition and run.

Versioned as literal numbers so that a numpy upgrade can never move a landmark.
They were drawn once (see ``regenerate``) as angle_i = 2 pi i / 8 + N(0, 0.15^2),
radius_i = 5.0 + N(0, 0.4^2) from ``SeedSequence(20261213)``; a test checks
that ``regenerate()`` still reproduces them.
"""

from __future__ import annotations

import numpy as np

MAP_VERSION = 1
K = 8
SENSOR_RANGE_SCALE = 6.0  # m; the range feature is r / 6

LANDMARKS = np.array(
    [
        (5.763998005828272, 0.43131067570575365),
        (3.2291319145363975, 3.2931589774085253),
        (1.1913583909426366, 5.022260605678605),
        (-4.814851870594676, 1.7373138693413575),
        (-5.523736963266516, -0.3503871569930951),
        (-3.846006722838474, -2.8767614606842535),
        (1.1734957279932574, -4.409697510966871),
        (3.4389346909734875, -4.154507655942907),
    ]
)
LANDMARKS.setflags(write=False)


def regenerate() -> np.ndarray:
    """Redraw the map from its seed: (K, 2) positions in m."""
    rng = np.random.default_rng(np.random.SeedSequence(20261213))
    i = np.arange(K)
    ang = 2 * np.pi * i / K + rng.normal(0, 0.15, K)
    rad = 5.0 + rng.normal(0, 0.4, K)
    return np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
