"""The recorder's progress rule (quad_bringup.record.progress), on a fake clock: no DDS."""
from quad_bringup.record.progress import RecordingProgress

TOPICS = ['/quad/truth', '/quad/control', '/observers/smo/estimate']
TIMEOUT_S = 2.0
STARTUP_S = 30.0


def progress_at(now=0.0):
    return RecordingProgress(TOPICS, TIMEOUT_S, STARTUP_S, now)


def hear_all(rec, k, now, topics=TOPICS):
    for topic in topics:
        rec.heard(topic, k, now)


def test_progress_is_the_slowest_topic():
    rec = progress_at()
    assert rec.progress() == -1
    hear_all(rec, 0, 0.1)
    rec.heard('/quad/truth', 1, 0.2)
    assert rec.progress() == 0
    assert rec.heard('/quad/truth', 1, 0.3) == (False, False)     # not a new step
    assert rec.lagging(1) == ['/quad/control', '/observers/smo/estimate']


def test_a_topic_behind_for_timeout_s_stops_holding_progress_back_and_counts_again():
    rec = progress_at()
    hear_all(rec, 0, 0.0)
    now = 0.0
    for k in range(1, 30):          # two topics advance every 0.1 s; the estimate is silent
        now = k * 0.1
        hear_all(rec, k, now, TOPICS[:2])
        newly = rec.check_silent(now)
        if now <= 0.1 + TIMEOUT_S:   # behind since 0.1 s
            assert newly == [] and rec.progress() == 0
    assert rec.silent == {'/observers/smo/estimate'}
    assert rec.progress() == 29
    assert rec.heard('/observers/smo/estimate', 1, now) == (True, True)
    assert rec.progress() == 1                      # it counts again at once


def test_the_limit_is_reported_with_the_step():
    rec = progress_at()
    hear_all(rec, 0, 0.0)
    hear_all(rec, 1, 0.1, TOPICS[:2])
    rec.check_silent(0.1)
    rec.check_silent(0.2 + 0.5)
    rec.check_silent(0.2 + 1.0)
    rec.check_silent(0.2 + 1.5)
    assert rec.check_silent(0.2 + 2.0) == [('/observers/smo/estimate', TIMEOUT_S, 0)]
    assert rec.check_silent(0.2 + 2.1) == []         # once


def test_a_first_delivery_has_the_startup_limit():
    rec = progress_at()
    hear_all(rec, 0, 0.0, TOPICS[:2])               # the estimate has never spoken
    now = 0.0
    while now < STARTUP_S - 1.0:
        now += 0.5
        assert rec.check_silent(now) == []
    while not rec.silent:
        now += 0.5
        rec.check_silent(now)
    assert STARTUP_S < now <= STARTUP_S + 1.0


def test_waiting_with_the_others_is_not_silence():
    rec = progress_at()
    hear_all(rec, 5, 0.0)
    for i in range(1, 20):                          # everyone waits (the plant is stalled)
        assert rec.check_silent(i * 0.5) == []
    assert rec.progress() == 5


def test_a_recorder_that_did_not_run_does_not_blame_the_publishers():
    rec = progress_at()
    hear_all(rec, 0, 0.0)
    hear_all(rec, 1, 0.1, TOPICS[:2])
    assert rec.check_silent(0.1) == []
    # the recorder was stopped for 10 s: the estimate's backlog is not its silence
    assert rec.check_silent(10.1) == []
    now, newly = 10.1, []
    while not newly:                                # then checked every 0.5 s again
        now += 0.5
        newly = rec.check_silent(now)
    assert now > 10.1 + TIMEOUT_S


def test_join_and_leave():
    rec = progress_at()
    hear_all(rec, 10, 0.0)
    joiner = '/observers/ekf/estimate'
    rec.joined(joiner, 11, 0.0)                     # owes nothing before step 11
    assert rec.progress() == 10
    assert joiner in rec.first_pending
    hear_all(rec, 11, 0.1)
    assert rec.progress() == 10                     # the joiner has not delivered 11 yet
    rec.heard(joiner, 11, 0.2)
    assert rec.progress() == 11 and joiner not in rec.first_pending
    rec.left(joiner)
    assert not rec.counts(joiner)
    hear_all(rec, 12, 0.3)
    assert rec.progress() == 12
