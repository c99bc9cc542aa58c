"""The campaign tool's --resume (labsim.campaign): an interrupted campaign continues where it
stopped, and a results file of another campaign is refused with the difference. Plain pytest."""
import json
from pathlib import Path

import pytest

from labsim import campaign

PARTIAL = Path(__file__).resolve().parent.parent / 'bench' / 'results' / 'diagnosis_campaign.json'


def _one_case_campaign(tmp_path):
    """The shipped partial run cut down to a campaign of one realisation (none, the first seed),
    which it holds."""
    res = json.loads(PARTIAL.read_text())
    res['config'].update(n=1, effects=['none'])
    (eff, seed, gen), = campaign.plan(['none'], 1, res['config']['seed'])
    res['records'] = [r for r in res['records'] if (r['effect'], r['seed'], r['generator']) == (eff, seed, gen)]
    assert len(res['records']) == 1
    path = tmp_path / 'partial.json'
    path.write_text(json.dumps(res))
    return path, res['records'][0]


def test_a_resumed_campaign_keeps_the_records_it_has_and_says_where_it_resumed(tmp_path, capsys):
    path, rec = _one_case_campaign(tmp_path)
    out = tmp_path / 'out.json'
    assert campaign.main(['--n', '1', '--effects', 'none', '--states', 'refitted', '--no-fit', '--jobs', '1',
                          '--cache', str(tmp_path / 'cache'), '--resume', str(path), '--out', str(out)]) == 0
    res = json.loads(out.read_text())
    assert res['records'] == [rec] and res['done'] == res['planned'] == 1
    assert res['config']['resumed']['from'] == str(path) and res['config']['resumed']['records_kept'] == 1
    earlier = json.loads(path.read_text())['config']
    assert res['config']['resumed']['earlier'] == {k: earlier[k] for k in ('note', 'resumed') if k in earlier}
    assert res['config']['resumed']['earlier']                    # the earlier run's own story kept
    assert not (tmp_path / 'cache').exists()                      # nothing generated, nothing re-run
    assert '0 realisations' in capsys.readouterr().out


def test_resuming_another_campaign_is_refused_with_the_difference(tmp_path):
    path, _ = _one_case_campaign(tmp_path)
    with pytest.raises(SystemExit, match=r"states 'refitted' there, 'smoothed' here"):
        campaign.main(['--n', '1', '--effects', 'none', '--states', 'smoothed', '--no-fit', '--jobs', '1', '--resume', str(path),
                       '--out', str(tmp_path / 'out.json')])
    # a file from before --generators ran on the two engines of then
    with pytest.raises(SystemExit, match=r"generators \['hybrid', 'bullet'\] there, \['mujoco'\] here"):
        campaign.main(['--n', '1', '--effects', 'none', '--states', 'refitted', '--no-fit', '--jobs', '1',
                       '--generators', 'mujoco', '--resume', str(path), '--out', str(tmp_path / 'out.json')])
    with pytest.raises(SystemExit, match='cannot read it'):
        campaign.main(['--n', '1', '--resume', str(tmp_path / 'missing.json'), '--out', str(tmp_path / 'o.json')])


def test_only_runs_some_cases_of_the_whole_plan_and_a_whole_campaign_resumes_from_it(tmp_path, capsys):
    """``--only``: the realisations of those cases that the plan of ``--effects`` makes (the same
    draws and engines), nothing else; its results file is part of the same campaign, so a run
    with other ``--only`` cases (or none) resumes from it."""
    path, rec = _one_case_campaign(tmp_path)
    res = json.loads(path.read_text())
    res['config'].update(effects=['none', 'cart_coulomb'], only=['none'])
    path.write_text(json.dumps(res))
    plan = campaign.plan(['none', 'cart_coulomb'], 1, res['config']['seed'])
    assert (rec['effect'], rec['seed'], rec['generator']) == plan[0]    # the whole plan's own draw
    out = tmp_path / 'out.json'
    assert campaign.main(['--n', '1', '--effects', 'none', 'cart_coulomb', '--only', 'none', '--states', 'refitted',
                          '--no-fit', '--jobs', '1', '--cache', str(tmp_path / 'cache'), '--resume', str(path),
                          '--out', str(out)]) == 0
    res = json.loads(out.read_text())
    assert res['records'] == [rec] and res['done'] == res['planned'] == 1 and res['config']['only'] == ['none']
    assert not (tmp_path / 'cache').exists()                      # cart_coulomb's draw not run
    assert '0 realisations' in capsys.readouterr().out
    with pytest.raises(SystemExit):
        campaign.main(['--n', '1', '--only', 'no_such_effect', '--out', str(out)])


def test_a_record_keeps_a_digest_of_the_recordings_it_was_made_from(tmp_path):
    """campaign.data_digest (kept in every record as ``data_sha256``). Criteria (before the run):
    the same bytes give the same digest; one changed byte in one run changes it; a run renamed
    changes it; files that are not recordings (truth.json) do not enter it."""
    for i in (1, 2):
        (tmp_path / f'run{i}.csv').write_text(f't_ms,pwm_pct\n0,{i}.0\n10,0.5\n')
    (tmp_path / 'truth.json').write_text('{}')
    d = campaign.data_digest(tmp_path)
    assert len(d) == 64 and d == campaign.data_digest(tmp_path)
    (tmp_path / 'truth.json').write_text('{"other": 1}')
    assert campaign.data_digest(tmp_path) == d
    (tmp_path / 'run2.csv').write_text('t_ms,pwm_pct\n0,2.0\n10,0.6\n')
    assert campaign.data_digest(tmp_path) != d
    (tmp_path / 'run2.csv').write_text('t_ms,pwm_pct\n0,2.0\n10,0.5\n')
    assert campaign.data_digest(tmp_path) == d
    (tmp_path / 'run2.csv').rename(tmp_path / 'run3.csv')
    assert campaign.data_digest(tmp_path) != d


def test_the_plan_alternates_the_engines_it_is_given():
    """By default the two engines of the stored campaigns, alternating from the seed; with
    ``generators`` every realisation in those (the same effects and seeds)."""
    two = campaign.plan(['none', 'cart_coulomb', 'pole_coulomb'], 2, 1)
    assert {g for _, _, g in two} == {'hybrid', 'bullet'}
    assert [g for _, _, g in two[:2]] == ['bullet', 'hybrid']
    mj = campaign.plan(['none', 'cart_coulomb', 'pole_coulomb'], 2, 1, ('mujoco',))
    assert [(e, s) for e, s, _ in mj] == [(e, s) for e, s, _ in two] and {g for _, _, g in mj} == {'mujoco'}
