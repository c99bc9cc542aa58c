"""Effects on the way from the PWM command to the cart force: dead band, asymmetry, lag, delay.

The actuator chain, in order (see :mod:`pend_plant.kernel`): command u (% PWM, held over each
sample period) -> ``input_delay`` -> ``pwm_deadband`` -> saturation at +-100 % -> gain (N per %),
made direction-dependent by ``actuator_asymmetry`` -> ``actuator_lag`` -> force on the cart.
"""
from .base import Effect, Param


class PWMDeadband(Effect):
    id = 'pwm_deadband'
    kind = 'input'
    code = 20
    story = 'small PWM commands do nothing: the motor needs a minimum voltage to overcome its brushes and gearing'
    params = (Param('width', '%', 5.0, 0.0, 100.0,
                    'half-width of the dead band; u -> sign(u)(|u| - width) outside it'),)
    aliases = ('cart_coulomb',)
    tell_apart = ('slow PWM ramps from rest and a hand push with the motor off: a dead band hides small '
                  'commands whatever pushes, Coulomb friction also resists an external push')


class ActuatorLag(Effect):
    id = 'actuator_lag'
    kind = 'input'
    code = 21
    story = 'the motor current and belt take time to build up force: a first-order lag between PWM and force'
    params = (Param('tau', 's', 0.02, 1e-4, 1.0, 'time constant of the first-order lag'),)


class InputDelay(Effect):
    id = 'input_delay'
    kind = 'input'
    code = 22
    story = 'the command reaches the motor late: serial transfer, computation and PWM update add a dead time'
    params = (Param('delay', 's', 0.01, 0.0, 0.5, 'dead time between command and actuator'),)


class ActuatorAsymmetry(Effect):
    id = 'actuator_asymmetry'
    kind = 'input'
    code = 23
    story = ('the drive pushes harder one way than the other: an H-bridge whose two halves differ, '
             'brushes set off neutral, a belt or gearing that slips more one way')
    params = (Param('asym', '1', 0.1, -0.6, 0.6,
                    'fractional gain difference by direction: force = gain (1 + asym sign(u)) u, so the '
                    'gain is (1 + asym) times the nominal toward +x and (1 - asym) times it toward -x'),)
    aliases = ('cart_bias_force',)
    tell_apart = ('open-loop PWM pulses of both signs at two sizes (say 10 % and 20 %) from rest: a bias '
                  'force adds the same push to every pulse, whatever its size; an asymmetry makes the '
                  'difference between the + and - responses grow with the command')
