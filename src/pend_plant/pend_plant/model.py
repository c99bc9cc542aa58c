"""The cart-pole model: nominal physical parameters, actuator, and the effects composed onto it.

A :class:`Model` is immutable; ``with_effects``, ``without`` and ``with_params`` return new models.
Every scalar parameter has a dotted name, used by model files, fitting and the command line:

* ``plant.cart_mass`` (M, kg), ``plant.pole_mass`` (m, kg), ``plant.pole_com_distance`` (l, m,
  pivot to the pole's centre of mass), ``plant.pole_inertia`` (I, kg*m^2, about the centre of mass
  in the equations of :mod:`pend_plant.kernel`), ``plant.gravity`` (m/s^2),
  ``plant.rail_length`` (m), ``plant.sample_time`` (Ts, s);
* ``actuator.gain`` (N of cart force per % PWM), ``actuator.saturation`` (% PWM);
* ``<effect id>.<parameter>`` for every effect, e.g. ``cart_coulomb.b_c`` (N).

Conventions: SI, x from the rail's left end (+x right), theta = 0 upright and positive when the
pole's top leans toward +x. The input is the PWM command in percent, mapped to force by the
actuator (``gain`` * sat(u, +-saturation)) after the input effects.
"""
from dataclasses import dataclass, field, replace
import math
import os

import numpy as np
import yaml

from .effects import CATALOG, Effect, EffectError, make_effect
from .kernel import NPAR

PLANT_KEYS = {
    # name: (unit, lower, upper, meaning)
    'cart_mass': ('kg', 1e-6, 1e3, 'M, cart mass'),
    'pole_mass': ('kg', 1e-6, 1e3, 'm, pole mass'),
    'pole_com_distance': ('m', 1e-6, 100.0, 'l, pivot to the pole centre of mass'),
    'pole_inertia': ('kg*m^2', 0.0, 1e3, 'I, pole inertia about its centre of mass'),
    'gravity': ('m/s^2', 0.0, 100.0, 'g'),
    'rail_length': ('m', 0.0, 100.0, 'usable rail length (0: no end stops)'),
    'sample_time': ('s', 1e-5, 10.0, 'Ts, command and measurement period'),
}
ACTUATOR_KEYS = {
    'gain': ('N/%', 0.0, 1e4, 'cart force per % PWM'),
    'saturation': ('%', 0.0, 100.0, 'largest |PWM| the bridge applies'),
}


class ModelError(ValueError):
    """A model file or parameter is invalid; the message names the file, key and value."""


@dataclass(frozen=True)
class CartPoleParams:
    cart_mass: float
    pole_mass: float
    pole_com_distance: float
    pole_inertia: float
    gravity: float = 9.81
    rail_length: float = 0.866
    sample_time: float = 0.01


@dataclass(frozen=True)
class Actuator:
    gain: float = 1.0
    saturation: float = 100.0


def _check(where, key, value, unit, lower, upper):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f'{where}: {key} = {value!r} is not a number')
    value = float(value)
    if not math.isfinite(value):
        raise ModelError(f'{where}: {key} = {value!r} is not finite')
    if not lower <= value <= upper:
        raise ModelError(f'{where}: {key} = {value} {unit} is outside [{lower}, {upper}]')
    return value


@dataclass(frozen=True)
class Model:
    """The cart-pole model (``kind: cartpole``); :class:`pend_plant.arm.ArmModel` reuses its
    composition and named-parameter machinery for the helicopter arm with its own key tables."""

    name: str
    plant: CartPoleParams
    actuator: Actuator = Actuator()
    effects: tuple = ()
    free: tuple = ()
    description: str = ''
    source: str = ''
    meta: dict = field(default_factory=dict, compare=False)

    kind = 'cartpole'            # the plant type a model file names with ``kind:`` (default)
    PLANT_KEYS = PLANT_KEYS
    ACTUATOR_KEYS = ACTUATOR_KEYS
    make_effect = staticmethod(make_effect)   # builds the effects this plant type takes

    # --- composition -------------------------------------------------------------------------
    def with_effects(self, *effects):
        """This model plus the given effects (an effect of the same id is replaced)."""
        ids = {e.id for e in effects}
        kept = tuple(e for e in self.effects if e.id not in ids)
        return replace(self, effects=kept + tuple(effects))

    def without(self, *effect_ids):
        """This model without the given effects, nor their parameters among the free ones."""
        return replace(self, effects=tuple(e for e in self.effects if e.id not in effect_ids),
                       free=tuple(n for n in self.free if n.split('.', 1)[0] not in effect_ids))

    def effect(self, effect_id):
        for e in self.effects:
            if e.id == effect_id:
                return e
        return None

    def has(self, effect_id):
        return self.effect(effect_id) is not None

    @property
    def output_effects(self):
        return tuple(e for e in self.effects if e.kind == 'output')

    @property
    def dynamic_effects(self):
        return tuple(e for e in self.effects if e.kind != 'output')

    # --- parameters by name ------------------------------------------------------------------
    def param_names(self):
        names = [f'plant.{k}' for k in self.PLANT_KEYS] + [f'actuator.{k}' for k in self.ACTUATOR_KEYS]
        for e in self.effects:
            names += [f'{e.id}.{p.name}' for p in e.params]
        return names

    def get(self, name):
        group, _, key = name.partition('.')
        if group == 'plant' and key in self.PLANT_KEYS:
            return getattr(self.plant, key)
        if group == 'actuator' and key in self.ACTUATOR_KEYS:
            return getattr(self.actuator, key)
        e = self.effect(group)
        if e is not None and key in e.values:
            return e.values[key]
        raise ModelError(f'{self.name}: no parameter {name!r}; it has {", ".join(self.param_names())}')

    def bounds(self, name):
        """(lower, upper, unit) of a named parameter."""
        group, _, key = name.partition('.')
        if group == 'plant' and key in self.PLANT_KEYS:
            unit, lo, hi, _ = self.PLANT_KEYS[key]
            return lo, hi, unit
        if group == 'actuator' and key in self.ACTUATOR_KEYS:
            unit, lo, hi, _ = self.ACTUATOR_KEYS[key]
            return lo, hi, unit
        e = self.effect(group)
        for p in (e.params if e else ()):
            if p.name == key:
                return p.lower, p.upper, p.unit
        raise ModelError(f'{self.name}: no parameter {name!r}')

    def with_params(self, values):
        """A copy with the named parameters set (``{'actuator.gain': 0.3, 'cart_coulomb.b_c': 0.2}``)."""
        plant = {}
        act = {}
        per_effect = {}
        for name, value in values.items():
            group, _, key = name.partition('.')
            lo, hi, unit = self.bounds(name)
            value = _check(self.name, name, value, unit, lo, hi)
            if group == 'plant':
                plant[key] = value
            elif group == 'actuator':
                act[key] = value
            else:
                per_effect.setdefault(group, {})[key] = value
        effects = tuple(e.copy(**per_effect[e.id]) if e.id in per_effect else e for e in self.effects)
        return replace(self, plant=replace(self.plant, **plant), actuator=replace(self.actuator, **act),
                       effects=effects)

    def with_free(self, *names):
        for n in names:
            self.get(n)
        return replace(self, free=tuple(dict.fromkeys(self.free + tuple(names))))

    # --- what the integrator reads -----------------------------------------------------------
    def plant_vector(self):
        p = self.plant
        return np.array([p.cart_mass, p.pole_mass, p.pole_com_distance, p.pole_inertia, p.gravity,
                         p.rail_length, self.actuator.gain, self.actuator.saturation], dtype=float)

    def effect_arrays(self):
        """(codes, P): law codes and parameter rows of the force, torque and input effects."""
        dyn = self.dynamic_effects
        codes = np.array([e.code for e in dyn], dtype=np.int64)
        P = np.zeros((len(dyn), NPAR))
        for j, e in enumerate(dyn):
            vec = e.vector()
            P[j, :len(vec)] = vec
        return codes, P

    # --- files -------------------------------------------------------------------------------
    def to_dict(self):
        d = {'name': self.name}
        if self.description:
            d['description'] = self.description
        if self.source:
            d['source'] = self.source
        if self.kind != 'cartpole':
            d['kind'] = self.kind
        d['plant'] = {k: getattr(self.plant, k) for k in self.PLANT_KEYS}
        d['actuator'] = {k: getattr(self.actuator, k) for k in self.ACTUATOR_KEYS}
        d['effects'] = [dict(id=e.id, **e.values) for e in self.effects]
        if self.free:
            d['free'] = list(self.free)
        d.update({k: v for k, v in self.meta.items() if k in ('fit', 'notes')})
        return d

    def save(self, path):
        with open(path, 'w') as f:
            yaml.safe_dump(self.to_dict(), f, sort_keys=False)
        return path



def models_dirs():
    """Folders searched for shipped model files: $PEND_MODEL_PATH, the install share, the source."""
    here = os.path.dirname(os.path.abspath(__file__))
    dirs = [d for d in os.environ.get('PEND_MODEL_PATH', '').split(os.pathsep) if d]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(os.path.join(prefix, 'share', 'pend_plant', 'models'))
    dirs.append(os.path.join(here, '..', 'models'))                       # source tree
    dirs.append(os.path.join(here, '..', '..', '..', '..', 'share', 'pend_plant', 'models'))
    return [os.path.normpath(d) for d in dirs]


def shipped_models():
    names = set()
    for d in models_dirs():
        if os.path.isdir(d):
            names |= {f[:-5] for f in os.listdir(d) if f.endswith('.yaml')}
    return sorted(names)


def _find(name):
    if os.path.sep in name or name.endswith(('.yaml', '.yml')) or os.path.exists(name):
        if not os.path.exists(name):
            raise ModelError(f'{name}: no such model file')
        return name
    for d in models_dirs():
        path = os.path.join(d, name + '.yaml')
        if os.path.exists(path):
            return path
    raise ModelError(f'unknown model {name!r}; shipped models: {", ".join(shipped_models())}')


_TOP_KEYS = {'kind', 'name', 'description', 'source', 'plant', 'actuator', 'effects', 'free', 'cases',
             'fit', 'notes'}


def model_from_dict(d, where='<dict>', case=None):
    """Build a model from the dictionary form of a model file, validating every key and value."""
    if not isinstance(d, dict):
        raise ModelError(f'{where}: a model file must be a mapping, got {type(d).__name__}')
    kind = d.get('kind', 'cartpole')
    if kind == 'arm':  # the helicopter arm (seed 002): its own parameters and effect set
        from .arm import arm_model_from_dict
        return arm_model_from_dict(d, where=where, case=case)
    if kind != 'cartpole':
        raise ModelError(f'{where}: kind = {kind!r}; known kinds: cartpole, arm')
    unknown = set(d) - _TOP_KEYS
    if unknown:
        raise ModelError(f'{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}')
    if case is not None:
        cases = d.get('cases') or {}
        if case not in cases:
            raise ModelError(f'{where}: no case {case!r}; cases: {", ".join(cases) or "none"}')
        merged = {k: v for k, v in d.items() if k != 'cases'}
        for key, value in cases[case].items():
            if key not in ('effects', 'plant', 'actuator', 'description', 'free'):
                raise ModelError(f'{where}: cases.{case}: unknown key {key!r}')
            if isinstance(value, dict):
                merged[key] = dict(merged.get(key) or {}, **value)
            else:
                merged[key] = value
        d = merged
    plant_in = d.get('plant') or {}
    if not isinstance(plant_in, dict):
        raise ModelError(f'{where}: plant must be a mapping')
    for key in plant_in:
        if key not in PLANT_KEYS:
            raise ModelError(f'{where}: plant.{key}: unknown key; allowed: {", ".join(PLANT_KEYS)}')
    for key in ('cart_mass', 'pole_mass', 'pole_com_distance', 'pole_inertia'):
        if key not in plant_in:
            raise ModelError(f'{where}: plant.{key} is missing')
    plant = CartPoleParams(**{k: _check(where, f'plant.{k}', v, *PLANT_KEYS[k][:3])
                              for k, v in plant_in.items()})
    act_in = d.get('actuator') or {}
    for key in act_in:
        if key not in ACTUATOR_KEYS:
            raise ModelError(f'{where}: actuator.{key}: unknown key; allowed: {", ".join(ACTUATOR_KEYS)}')
    actuator = Actuator(**{k: _check(where, f'actuator.{k}', v, *ACTUATOR_KEYS[k][:3])
                           for k, v in act_in.items()})
    effects = []
    for i, item in enumerate(d.get('effects') or []):
        if isinstance(item, str):
            item = {'id': item}
        if not isinstance(item, dict) or 'id' not in item:
            raise ModelError(f'{where}: effects[{i}] must be a mapping with an id')
        values = {k: v for k, v in item.items() if k != 'id'}
        if item['id'] not in CATALOG:
            raise ModelError(f'{where}: effects[{i}]: unknown effect {item["id"]!r}; '
                             f'known: {", ".join(CATALOG)}')
        for k, v in values.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ModelError(f'{where}: {item["id"]}.{k} = {v!r} is not a number')
        try:
            effects.append(make_effect(item['id'], **values))
        except EffectError as exc:
            raise ModelError(f'{where}: {exc}') from None
    model = Model(name=str(d.get('name', os.path.basename(where))) + (f':{case}' if case else ''),
                  plant=plant, actuator=actuator, effects=tuple(effects),
                  description=str(d.get('description', '')), source=str(d.get('source', '')),
                  meta={k: d[k] for k in ('fit', 'notes', 'cases') if k in d})
    free = d.get('free') or []
    try:
        return model.with_free(*free)
    except ModelError as exc:
        raise ModelError(f'{where}: free: {exc}') from None


def load_model(name_or_path, case=None):
    """Load a shipped model (``'utfpr2022'``, ``'londrina2022:viscous'``) or a YAML file.

    ``name:case`` (or ``case=``) selects one of the file's ``cases`` (e.g. seed 003's friction cases).
    """
    if isinstance(name_or_path, Model):
        return name_or_path
    name = str(name_or_path)
    if case is None and ':' in name and not os.path.exists(name):
        name, case = name.rsplit(':', 1)
    path = _find(name)
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
    except yaml.YAMLError as exc:
        raise ModelError(f'{path}: not valid YAML: {exc}') from None
    return model_from_dict(d, where=path, case=case)


__all__ = ['Actuator', 'CartPoleParams', 'Effect', 'Model', 'ModelError', 'load_model',
           'model_from_dict', 'shipped_models']
