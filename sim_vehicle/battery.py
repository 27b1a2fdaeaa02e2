"""A simple battery: enough for BATTERY_STATUS / SYS_STATUS to look like a discharging pack."""
from __future__ import annotations


class Battery:
    """4S LiPo, linear discharge 16.8 V -> 13.2 V, current ~ idle + k * (thrust/weight)^1.5."""

    def __init__(self, capacity_mah: float):
        self.capacity_mah = capacity_mah
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.voltage_v = 16.8

    def update(self, thrust_N: float, weight_N: float, armed: bool, dt_s: float):
        self.current_a = (0.4 + 12.0 * (thrust_N / weight_N) ** 1.5) if armed else 0.4
        self.consumed_mah += self.current_a * dt_s / 3.6
        frac = min(self.consumed_mah / self.capacity_mah, 1.0)
        self.voltage_v = 16.8 - 3.6 * frac - 0.01 * self.current_a

    @property
    def remaining_pct(self) -> float:
        return max(0.0, 100.0 * (1.0 - self.consumed_mah / self.capacity_mah))
