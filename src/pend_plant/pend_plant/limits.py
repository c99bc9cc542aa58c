"""The operating limits of the real plant (firmware ``checkLimits()``, SPEC section 1).

Outside them the controllers are switched off and the motor stopped: cart within 5-95 % of the
rail (0.0433-0.8227 m on the 0.866 m rail), pole within +-36 degrees (20 % of 180 degrees).
"""
from dataclasses import dataclass
import math


@dataclass(frozen=True)
class OperatingLimits:
    cart_min: float = 0.05 * 0.866      # m from the rail's left end
    cart_max: float = 0.95 * 0.866      # m
    theta_max: float = math.radians(36.0)  # rad, |theta| limit

    @classmethod
    def for_rail(cls, rail_length, low_pct=5.0, high_pct=95.0, theta_max_deg=36.0):
        if rail_length <= 0:  # unbounded rail (seed 003's simulations): no cart limit
            return cls(-math.inf, math.inf, math.radians(theta_max_deg))
        return cls(rail_length * low_pct / 100.0, rail_length * high_pct / 100.0,
                   math.radians(theta_max_deg))

    def violation(self, x, theta):
        """None inside the limits, else the reason as a sentence."""
        if not self.cart_min <= x <= self.cart_max:
            return (f'cart at {x:.4f} m left the operating range '
                    f'[{self.cart_min:.4f}, {self.cart_max:.4f}] m')
        if abs(theta) > self.theta_max:
            return (f'pole at {math.degrees(theta):.1f} deg beyond the '
                    f'+-{math.degrees(self.theta_max):.0f} deg limit')
        return None

    def inside(self, x, theta):
        return self.violation(x, theta) is None
