"""Progress bars of the long factory commands (issue 17): a bar with an ETA on a terminal,
nothing when stderr is a file or a pipe; training writes its loss curve as a PNG beside
the checkpoint."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np
import pytest
import torch

from core.factory.progress import Progress
from core.factory.training.denoiser_training import train_denoiser
from core.factory.training.loop import LOSS_PICTURE, TrainConfig
from tiny_models import tiny_config, tiny_shard

torch.set_num_threads(1)


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_on_a_terminal_it_draws_and_logs_above_the_bar():
    out = FakeTerminal()
    with Progress(4, "eval sit", unit="scene", stream=out) as bar:
        for _ in range(4):
            bar.update(1, postfix="ok")
        bar.write("  4/4 scenes")
    text = out.getvalue()
    assert "\r" in text and "eval sit: 100%" in text and "4/4 [" in text and "scene" in text and "ok" in text
    assert "  4/4 scenes\n" in text and text.endswith("\n")


def test_the_total_can_be_set_once_known():
    out = FakeTerminal()
    bar = Progress(0, "data sit", unit="unit", stream=out)
    bar.total = 5
    bar.update(2)
    bar.close()
    assert bar.total == 5 and bar.done == 2 and "2/5" in out.getvalue()


def test_it_writes_nothing_where_stderr_is_no_terminal():
    out = io.StringIO()
    with Progress(3, "train", stream=out) as bar:
        bar.update(3)
        bar.write("step 3/3 loss 0.1")
    assert out.getvalue() == "step 3/3 loss 0.1\n"


def _png_size_and_pixels(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = struct.unpack(">II", data[16:24])
    idat = data[data.index(b"IDAT") + 4:data.index(b"IEND") - 8]
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + 3 * w)[:, 1:].reshape(h, w, 3)
    return (w, h), raw


def test_training_writes_its_loss_curve_beside_the_checkpoint_and_no_bar_in_a_log(tmp_path, capsys):
    cfg = TrainConfig(steps=6, batch_size=8, log_every=3, checkpoint_every=3)
    train_denoiser(tiny_shard(), tiny_config(), cfg, tmp_path, log=print)
    assert (tmp_path / "checkpoint.pt").is_file() and (tmp_path / LOSS_PICTURE).is_file()
    size, img = _png_size_and_pixels(tmp_path / LOSS_PICTURE)
    assert size == (640, 360)
    curve = (img[..., 2] > 150) & (img[..., 0] < 60)  # the running mean's blue line
    assert curve.sum() > 100
    captured = capsys.readouterr()
    assert "\r" not in captured.err and "step 6/6 loss" in captured.out


def test_training_on_a_terminal_draws_the_bar(tmp_path, monkeypatch):
    term = FakeTerminal()
    monkeypatch.setattr("sys.stderr", term)
    cfg = TrainConfig(steps=3, batch_size=8, log_every=1000, checkpoint_every=1000)
    train_denoiser(tiny_shard(), tiny_config(), cfg, None, log=None)
    text = term.getvalue()
    assert "\r" in text and "3/3 [" in text and "step" in text and "loss " in text
