"""Parse effect specifications given as text: ``"cart_coulomb:b_c=0.3,..."`` or ``"pole_viscous"``.

Used by the simulator node's ``effects`` parameter and the command line (``--add``).
"""
from .effects import EffectError, make_effect


def parse_effect(spec, make=make_effect):
    """``'id'`` or ``'id:name=value,name=value'`` -> an Effect (unnamed parameters keep defaults).

    ``make`` builds the effect from its id: a model's own ``make_effect`` (the arm's takes only
    the effects that apply to it)."""
    spec = spec.strip()
    effect_id, _, rest = spec.partition(':')
    values = {}
    for item in filter(None, (s.strip() for s in rest.split(','))):
        name, eq, value = item.partition('=')
        if not eq:
            raise EffectError(f'{spec!r}: expected name=value, got {item!r}')
        try:
            values[name.strip()] = float(value)
        except ValueError:
            raise EffectError(f'{spec!r}: {name.strip()} = {value!r} is not a number') from None
    return make(effect_id.strip(), **values)


def format_effect(effect):
    return effect.id + ':' + ','.join(f'{k}={v:g}' for k, v in effect.values.items())
