"""What the CLI test modules share."""

import signal


def sigint_default():
    """``preexec_fn`` of a child that a test interrupts: SIGINT back to its default action. A
    shell starts background jobs (``make test &``, nohup) with SIGINT ignored, children
    inherit that, and Python then never installs its KeyboardInterrupt handler: the child
    would finish as if never interrupted."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def one_line_error(result, *words):
    """A CliRunner result is the contract's bad-input answer: exit 2, one stderr line holding
    every one of ``words``, no traceback, nothing on stdout."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and result.stdout == ""
    for word in words:
        assert word in lines[0], (word, lines[0])
