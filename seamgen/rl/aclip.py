"""Adaptive clipping for PPO (`seamgen learn --clip adaptive`, `ppo.clip_mode: adaptive`).

The PPO clip range adapts to how far each update moved the policy: after every update the
mean approximate KL divergence between the old and the new policy (SB3's `train/approx_kl`,
the mean over the update's minibatches) is compared with a target; beyond `BAND`× the
target the clip range of the next update is divided by `FACTOR`, below 1/`BAND`× of it
multiplied by `FACTOR`, and kept within [`LOW`, `HIGH`] (the KL-adaptive rule of
Schulman et al. 2017, §4, applied to the clip range instead of a KL penalty).

`AdaptiveClip` is the mutable clip-range schedule SB3 calls once per update; its state is saved
in the checkpoint's state.json (seamgen.rl.train), so a resumed run continues with its clip
range and its history. `AdaptiveClipPPO` is SB3's PPO with the controller stepped after each update."""

from __future__ import annotations

import statistics

from stable_baselines3 import PPO

FACTOR = 1.5  # scale of one adjustment
BAND = 2.0  # no adjustment while target/BAND <= KL <= target·BAND
LOW, HIGH = 0.05, 0.4  # bounds of the clip range


class AdaptiveClip:
    """A clip-range schedule steered by the measured KL. `history[i]` is the clip range of
    update i (the last entry: the one the next update would use); `kls[i]` the KL measured
    after update i."""

    def __init__(self, start: float = 0.2, target_kl: float = 0.01, factor: float = FACTOR, band: float = BAND,
                 low: float = LOW, high: float = HIGH):
        if not (target_kl > 0 and factor > 1 and band >= 1 and 0 < low <= high):
            raise ValueError("adaptive clip needs target_kl > 0, factor > 1, band >= 1 and 0 < low <= high")
        self.target_kl, self.factor, self.band, self.low, self.high = target_kl, factor, band, low, high
        self.value = min(max(float(start), low), high)
        self.history: list[float] = [self.value]
        self.kls: list[float] = []

    def __call__(self, progress_remaining: float) -> float:  # SB3's Schedule signature
        return self.value

    def update(self, kl: float) -> float:
        """Record the KL of the update just made; returns the clip range of the next one."""
        kl = float(kl)
        self.kls.append(kl)
        if kl > self.target_kl * self.band:
            self.value /= self.factor
        elif kl < self.target_kl / self.band:
            self.value *= self.factor
        self.value = min(max(self.value, self.low), self.high)
        self.history.append(self.value)
        return self.value

    def summary(self) -> dict:
        h = self.history
        return {"mode": "adaptive", "target_kl": self.target_kl, "first": round(h[0], 6), "last": round(h[-1], 6),
                "min": round(min(h), 6), "max": round(max(h), 6), "updates": len(self.kls),
                "kl_median": round(statistics.median(self.kls), 6) if self.kls else None}

    def __repr__(self) -> str:
        return f"AdaptiveClip(value={self.value:.4g}, target_kl={self.target_kl}, updates={len(self.kls)})"


def adaptive_clip(model) -> AdaptiveClip | None:
    """The model's AdaptiveClip (SB3 wraps the schedule in a FloatSchedule), or None."""
    s = getattr(model, "clip_range", None)
    s = getattr(s, "value_schedule", s)
    return s if isinstance(s, AdaptiveClip) else None


def clip_summary(model, clip_range: float) -> dict:
    """The `clip` record of the train block: mode, target KL and the clip range's history
    (first, last, min, max); a fixed clip range is one value throughout."""
    ac = adaptive_clip(model)
    if ac is not None:
        return ac.summary()
    v = round(float(clip_range), 6)
    return {"mode": "fixed", "target_kl": None, "first": v, "last": v, "min": v, "max": v,
            "updates": int(model.num_timesteps) // max(int(model.n_steps) * int(model.n_envs), 1),
            "kl_median": None}


class AdaptiveClipPPO(PPO):
    """PPO whose AdaptiveClip schedule (if it has one) is stepped after every update with
    the update's mean approximate KL."""

    def train(self) -> None:
        super().train()
        ac = adaptive_clip(self)
        if ac is None:
            return
        kl = self.logger.name_to_value.get("train/approx_kl")
        if kl is not None:
            ac.update(float(kl))
            self.logger.record("train/clip_range_next", ac.value)
