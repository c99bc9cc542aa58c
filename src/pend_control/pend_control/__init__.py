"""Cascade PI-DF, LQR and sliding-mode controllers for the cart-pole, as tunable ROS 2 nodes.

Every controller is one object with ``reset()`` and ``step(measurement, setpoint) -> pwm_percent``
(measurement: (x m, xdot m/s, theta rad, thetadot rad/s); setpoint: cart position, m), used by the
nodes, :func:`pend_plant.simulate.closed_loop` and the offline tools alike.
"""

KINDS = ('cascade_pidf', 'lqr', 'smc')


def make_controller(kind, model=None, preset=None, **params):
    """A controller of ``kind`` in {'cascade_pidf', 'lqr', 'smc'}.

    model: a :class:`pend_plant.model.Model` or a model name (default 'utfpr2022'); the LQR and
    sliding-mode laws are designed on it, the cascade reads its sample time and rail length.
    preset: for 'cascade_pidf', a name of :data:`pend_control.presets.PRESETS`
    (default 'armax_rootlocus'). params: the controller's keyword arguments, e.g.
    ``make_controller('lqr', 'utfpr2022', Q=(10, 1, 100, 1), R=0.1, q_int=1.0)``, or for the cascade
    ``inner={'Kp': ...}``, ``u_max=70`` and dotted gains ``**{'inner.Kp': -90.0}``.
    """
    from pend_plant.model import load_model
    model = load_model('utfpr2022' if model is None else model)
    if kind == 'cascade_pidf':
        from .cascade import CascadePIDF, DEFAULT_PRESET
        from .presets import preset as get_preset
        gains = get_preset(preset or DEFAULT_PRESET)
        gains['inner'].update(params.pop('inner', {}))
        gains['outer'].update(params.pop('outer', {}))
        dotted = {k: params.pop(k) for k in list(params) if '.' in k}
        params.setdefault('Ts', model.plant.sample_time)
        params.setdefault('rail_length', model.plant.rail_length)
        ctrl = CascadePIDF(gains['inner'], gains['outer'], **params)
        if dotted:
            ctrl.set_params(**dotted)
        return ctrl
    if preset is not None:
        raise ValueError(f'presets are cascade PI-DF gains; {kind!r} takes parameters instead')
    if kind == 'lqr':
        from .lqr import LQRController
        return LQRController(model, **params)
    if kind == 'smc':
        from .smc import SlidingModeController
        return SlidingModeController(model, **params)
    raise ValueError(f'unknown controller kind {kind!r}; kinds: {", ".join(KINDS)}')


__all__ = ['KINDS', 'make_controller']
