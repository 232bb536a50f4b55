"""The paper's numbers, the data its reproduction is measured against: its grid of
preferences (the trajectory figure), its protocol (H x tau x gamma, 125 cells) and its
table "Simulation time of PEGs" (seconds for 1000 training episodes per cell). The
benchmarks (`benchmarks/protocol.py`, `benchmarks/run.py`) and the experiments
(`experiments/reproduce.py`) read them from here; docs/reproduction.md sets them beside
what this project measured.

`PAPER_SECONDS` is keyed by `(H, tau, gamma)`. The paper labels the second gamma row of the
H = 10 block "0.2"; every other block has 0.3 there, so it is taken as 0.3. All 125 cells
sum to 1,069,255 s, as the paper says (12.4 days)."""

from __future__ import annotations

import math

# the paper's grid of preferences (rows theta, columns phi, as its figure)
PAPER_PHIS = (math.pi / 2, 3 * math.pi / 8, math.pi / 4, math.pi / 8, 0.0)
PAPER_THETAS = (math.pi / 4, 3 * math.pi / 16, math.pi / 8, math.pi / 16, 0.0)

# the protocol: every (H, tau, gamma), 1000 episodes each, the paper preset otherwise
H_VALUES = (5, 10, 20, 30, 50)
TAU_VALUES = (1.0, 2.0, 5.0, 10.0, 20.0)
GAMMA_VALUES = (0.1, 0.3, 0.5, 0.7, 0.9)

# seconds per cell: a block per H, a row per gamma, a column per tau
_ROWS = {
    5: [
        [1002, 884, 1082, 1090, 1113],
        [1122, 944, 1256, 1309, 1425],
        [1368, 1023, 1407, 1543, 1613],
        [1595, 1149, 1628, 1772, 1846],
        [1702, 1395, 1821, 1931, 2061],
    ],
    10: [
        [1552, 1374, 1646, 1671, 1714],
        [1684, 1458, 1901, 1973, 2157],
        [2091, 1581, 2119, 2347, 2463],
        [2395, 1753, 2492, 2692, 2817],
        [2560, 2103, 2756, 2940, 3101],
    ],
    20: [
        [5038, 4454, 5443, 5464, 5598],
        [5657, 4738, 6328, 6580, 7133],
        [6879, 5136, 7059, 7753, 8079],
        [8021, 5763, 8165, 8889, 9238],
        [8557, 7010, 9152, 9663, 10330],
    ],
    30: [
        [8049, 7114, 8665, 8763, 5597],
        [8988, 7577, 10067, 10485, 11427],
        [10952, 8187, 11265, 12380, 12948],
        [12776, 9220, 13036, 14219, 14786],
        [13653, 11199, 14590, 15489, 16504],
    ],
    50: [
        [15044, 13292, 16232, 16356, 16699],
        [16839, 14184, 18865, 19638, 21409],
        [20521, 15355, 21123, 23161, 24225],
        [23969, 17242, 24421, 26618, 27736],
        [25551, 20945, 27358, 28994, 30994],
    ],
}

PAPER_SECONDS = {
    (h, tau, gamma): float(_ROWS[h][g][t])
    for h in H_VALUES
    for g, gamma in enumerate(GAMMA_VALUES)
    for t, tau in enumerate(TAU_VALUES)
}
PAPER_TOTAL_SECONDS = sum(PAPER_SECONDS.values())
assert PAPER_TOTAL_SECONDS == 1_069_255
