from vodrnn.parallel import run_jobs


def square_with_progress(job, report):
    for i in range(3):
        if report is not None:
            report(i + 1, 3)
    return job * job


def test_run_jobs_in_processes_forwards_progress_and_keeps_order():
    seen = []
    out = run_jobs(square_with_progress, {"b": 3, "a": 2, "c": 4}, workers=2,
                   progress=lambda name, done, total: seen.append((name, done, total)))
    assert list(out.items()) == [("b", 9), ("a", 4), ("c", 16)]
    assert {("a", 3, 3), ("b", 3, 3), ("c", 3, 3)} <= set(seen)


def test_run_jobs_in_process():
    assert run_jobs(square_with_progress, {"x": 5}, workers=1) == {"x": 25}
