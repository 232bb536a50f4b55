"""`mofql train`'s progress bar, apart from the command line so that only training loads
tqdm and the learner."""

from __future__ import annotations

from tqdm import tqdm

from mofql.train import EpisodeMetrics, Reporter


class ProgressReporter(Reporter):
    """A progress bar of episodes with the latest global hypervolume; it stays away when
    the output is not a terminal."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = tqdm(total=total, unit="ep", disable=None if enabled else True, leave=True)

    def episode(self, metrics: EpisodeMetrics) -> None:
        self.bar.set_postfix_str(
            f"HV {metrics.global_hypervolume:.4f} {metrics.outcome}", refresh=False
        )
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
