"""Playing a bag back at its recorded timing, without ROS: the ``replay`` node's core.

:func:`open_bag` checks a bag and the topics to play; :func:`out_topic` and :func:`live_plant`
are the safety rules (a replay must never drive a live plant); :class:`Player` plays the
messages in a thread, at ``rate`` times the recorded pace, once or in a loop. The node
(:mod:`pend_id.nodes.replay_node`) gives the player its publishers as callables and maps its
parameters onto it; tests drive it on a bag written here (``test/test_playback.py``).

Times: bag times are the recorded receive times in integer ns; the player waits on the
monotonic clock in s. Message ``k`` goes out ``(t_k - t_0) / rate`` s after the first; a change
of ``rate`` takes effect from the last message sent.
"""
import os
import threading
import time
from pathlib import Path

from pend_plant.params import number_in, validate

from .bagfile import BagError, bag_info, iter_raw

LIVE_TOPICS = ('pwm_cmd', 'joint_states', 'pwm_applied', 'setpoint', 'cart_goto')
"""Topics that move or describe the real plant: replayed under ``replay/`` unless ``live_control``."""
PLANT_TOPICS = ('joint_states', 'pwm_applied')
"""Published by a live plant (``plant_sim``, ``serial_bridge``): with ``live_control`` the replay
refuses while another node publishes one of them."""

DISCOVERY_S = 5.0
"""With ``live_control``, how long the replay looks for a live plant before it publishes anything:
DDS discovery takes a while (2.7 s seen on a loaded machine), and a check at once saw no plant next
to a running bridge: its first messages went out on the live topics before the per-message check
caught it."""

RULES = {'rate': number_in(0.0, 100.0, '(time factor)', open_low=True), 'delay': number_in(0.0, 60.0, 's')}
"""The checks of the node's numeric parameters."""


def open_bag(bag, wanted_topics):
    """Check the bag and the topics to play (``wanted_topics``: names with or without the leading
    slash; none or only blanks = all): (path, {topic: type}, duration s), or ValueError/BagError."""
    path = Path(os.path.expanduser(bag))
    info = bag_info(path)
    wanted = topic_names(wanted_topics)
    missing = wanted - {t.lstrip('/') for t in info['topics']}
    if missing:
        raise ValueError(f'{path} has no topic {", ".join(sorted(missing))} '
                         f'(it has {", ".join(sorted(info["topics"]))})')
    topics = {t: v['type'] for t, v in info['topics'].items() if not wanted or t.lstrip('/') in wanted}
    if not topics or sum(info['topics'][t]['count'] for t in topics) == 0:
        raise ValueError(f'{path}: no messages to play')
    return path, topics, info['duration_s']


def topic_names(names):
    """A parameter's topic names as a set, without leading slashes or blanks (none or only blanks:
    the empty set)."""
    return {t.strip().lstrip('/') for t in names if t.strip()}


def waited_topics(names, topics):
    """The played topics (keys of ``topics``, as :func:`open_bag` gives them) a replay waits for a
    subscriber on: ``names`` of the parameter ``wait_for_subscribers``; ValueError if one is not
    played."""
    wanted = topic_names(names)
    unplayed = wanted - {t.lstrip('/') for t in topics}
    if unplayed:
        raise ValueError(f'wait_for_subscribers: {", ".join(sorted(unplayed))} is not played '
                         f'(playing {", ".join(sorted(topics))})')
    return [t for t in topics if t.lstrip('/') in wanted]


def out_topic(topic, live):
    """Where a recorded topic is published: commands and plant states under replay/ unless ``live``."""
    name = topic.lstrip('/')
    return topic if live or name not in LIVE_TOPICS else f'/replay/{name}'


def live_plant(count_publishers, playing=()):
    """The plant topic someone else publishes now ('' if none). ``count_publishers(topic)``: the
    publishers of a topic on the graph; ``playing``: the topics the replay itself publishes (its own
    publisher of a plant topic is not a plant)."""
    for name in PLANT_TOPICS:
        own = 1 if any(t.lstrip('/') == name for t in playing) else 0
        if count_publishers(f'/{name}') > own:
            return name
    return ''


def wait_for_plant(find, seconds=DISCOVERY_S):
    """Call ``find()`` (-> a plant topic or '') for up to ``seconds`` s, every 0.05 s, until it
    names one; returns the last answer."""
    end = time.monotonic() + seconds
    busy = find()
    while not busy and time.monotonic() < end:
        time.sleep(0.05)
        busy = find()
    return busy


def live_refusal(busy):
    """Why a live_control replay does not start next to a plant publishing /``busy``."""
    return (f'live_control refused: another node publishes /{busy} (a plant or a bridge is running); '
            'a replay must not drive it')


class Player:
    """Plays one bag in a thread. ``send(topic, data, t_ns)`` publishes one serialized message
    recorded at ``t_ns``; ``report(level, text)`` logs ('ok' | 'error'); ``alive()`` is False once
    the process is shutting down (an exception of ``send`` then ends the play quietly); with
    ``live``, ``plant_up()`` names a plant topic someone else publishes ('' if none) and a live
    message is not sent while one does: the play stops. ``unheard()`` lists the topics the play
    waits for a subscriber on (the node's ``wait_for_subscribers``): the ``delay`` counts from when
    it is empty, so a subscriber started beside the replay misses nothing however long discovery
    takes.

    ``rate`` and ``loop`` may change while playing; ``done`` is set when the play has ended."""

    def __init__(self, rate, loop, send, report, alive, live=False, plant_up=lambda: '',
                 unheard=lambda: []):
        self.rate, self.loop, self.live = float(rate), bool(loop), live
        self.send, self.report, self.alive, self.plant_up = send, report, alive, plant_up
        self.unheard = unheard
        self.path, self.topics = None, []
        self.done = threading.Event()
        self._stop = threading.Event()
        self._reanchor = False
        self._thread = None

    @property
    def playing(self):
        """A bag was given: the player plays it, or has played it (one bag per player)."""
        return self._thread is not None

    def set_rate(self, rate):
        self.rate = float(rate)
        self._reanchor = True

    def change(self, values, wanted_topics):
        """A parameter change ({name: value}): (refusal reason or None, the bag to begin as
        :func:`open_bag` returns it, or None). Accepted, ``rate`` and ``loop`` are applied."""
        reason = validate(RULES, values)
        opened = None
        if reason is None and 'bag' in values:
            if self.playing:
                reason = f'already playing {self.path}: start another replay node for another bag'
            elif values['bag']:
                try:
                    opened = open_bag(values['bag'], wanted_topics)
                except (ValueError, BagError) as err:
                    reason = str(err)
        if reason is None:
            if 'rate' in values:
                self.set_rate(values['rate'])
            if 'loop' in values:
                self.loop = bool(values['loop'])
        return reason, opened

    def begin(self, path, topics, delay):
        """Play ``topics`` of the bag at ``path`` in a thread, from ``delay`` s on."""
        self.path, self.topics = path, list(topics)
        self._thread = threading.Thread(target=self.play, args=(delay,), daemon=True)
        self._thread.start()

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _wait_until(self, target):
        """Sleep until ``target()`` (monotonic s); False if the player stops first."""
        while not self._stop.is_set():
            left = target() - time.monotonic()
            if left <= 0:
                return True
            self._stop.wait(min(left, 0.05))
        return False

    def play(self, delay):
        """The play: each pass over the bag, until it ends (no ``loop``), stops or fails."""
        waiting = self.unheard()
        if waiting:
            self.report('ok', f'waiting for a subscriber on {", ".join(waiting)}')
            while self.unheard():
                if self._stop.wait(0.02):
                    self.done.set()
                    return
        start = time.monotonic() + delay
        if not self._wait_until(lambda: start):
            return
        passes = 0
        try:
            while not self._stop.is_set():
                count, last = 0, None
                anchor = None                      # (monotonic s, bag ns) that map onto each other
                for topic, _, t_ns, data in iter_raw(self.path, self.topics):
                    if anchor is None:
                        anchor = (time.monotonic(), t_ns)

                    def target():
                        nonlocal anchor
                        if self._reanchor:         # rate changed: keep going from the last message
                            self._reanchor = False
                            anchor = (time.monotonic(), last if last is not None else t_ns)
                        return anchor[0] + (t_ns - anchor[1]) * 1e-9 / self.rate

                    if not self._wait_until(target):
                        return
                    try:
                        if self.live and topic.lstrip('/') in LIVE_TOPICS and self.plant_up():
                            self.report('error', 'replay stopped: a plant started publishing')
                            return
                        self.send(topic, data, t_ns)
                    except Exception:              # the context went down under us (Ctrl-C)
                        if not self.alive():
                            return
                        raise
                    count, last = count + 1, t_ns
                passes += 1
                self.report('ok', f'replay pass {passes} done: {count} messages')
                if not self.loop:
                    break
        except BagError as err:
            self.report('error', f'replay stopped: {err}')
        finally:
            self.done.set()


__all__ = ['DISCOVERY_S', 'LIVE_TOPICS', 'PLANT_TOPICS', 'RULES', 'Player', 'live_plant', 'live_refusal',
           'open_bag', 'out_topic', 'topic_names', 'wait_for_plant', 'waited_topics']
