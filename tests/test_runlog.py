import numpy as np

from comms.runlog import LogParams, LogWriter, load_log, read_records


def test_records_round_trip_with_numpy(tmp_path):
    p = tmp_path / "v.msgpack"
    with LogWriter(p) as w:
        for i in range(5):
            w.write("step", t=0.2 * i, x=np.arange(12.0) + i, flag=True)
    log = load_log(p)
    tab = log.table("step")
    assert tab["x"].shape == (5, 12)
    np.testing.assert_allclose(tab["t"], [0, 0.2, 0.4, 0.6, 0.8])
    assert log.unread_bytes == 0


def test_truncated_tail_loses_only_the_last_record(tmp_path):
    p = tmp_path / "v.msgpack"
    with LogWriter(p) as w:
        for i in range(100):
            w.write("step", t=float(i), x=list(range(12)))
    data = p.read_bytes()
    p.write_bytes(data[:-7])          # a process killed in the middle of a write
    contents = read_records(p)
    assert len(contents.records) == 99
    assert contents.unread_bytes > 0
    assert contents.records[-1]["t"] == 98.0


def test_flush_bounds_what_a_crash_loses(tmp_path):
    p = tmp_path / "v.msgpack"
    w = LogWriter(p, LogParams(flush_every=10, flush_s=1e6))
    for i in range(25):
        w.write("step", t=float(i))
    # without close (as after SIGKILL): everything up to the last flush is on disk
    assert len(read_records(p).records) == 20
    w.close()
    assert len(read_records(p).records) == 25


def test_garbage_tail_is_tolerated(tmp_path):
    p = tmp_path / "v.msgpack"
    with LogWriter(p) as w:
        w.write("a", t=1.0)
    with open(p, "ab") as fh:
        fh.write(b"\xc1\xc1\xc1")     # never-used msgpack byte
    contents = read_records(p)
    assert len(contents.records) == 1
    assert contents.unread_bytes == 3
