"""LowLevelDecoder on a batched TorchRL env: specs, decoding, and what the collector keeps."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import Compose, EnvBase, ObservationNorm, TransformedEnv
from torchrl.envs.utils import check_env_specs

from footsteps.decoders import LowLevelDecoder, MocapActDecoder
from footsteps.decoders.testing import write_mocapact_checkpoint

OBSERVATIONS = {
    "joints_pos": 56,
    "joints_vel": 56,
    "sensors_velocimeter": 3,
    "sensors_gyro": 3,
    "end_effectors_pos": 12,
    "world_zaxis": 3,
    "actuator_activation": 56,
    "sensors_touch": 10,
    "sensors_torque": 6,
}
EMBED = 4
N = 3


class DummyWalkerEnv(EnvBase):
    """Random proprioception; echoes the received joint targets as next joints_pos."""

    def __init__(self, batch=N, action_size=56, observations=OBSERVATIONS, obs_dtype=torch.float32):
        super().__init__(batch_size=torch.Size([batch]))
        self.obs_dtype = obs_dtype
        self.observation_spec = Composite(
            {k: Unbounded(shape=(batch, d), dtype=obs_dtype) for k, d in observations.items()}, shape=(batch,)
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(batch, action_size))
        self.reward_spec = Unbounded(shape=(batch, 1))
        self.received = []
        self.generator = torch.Generator().manual_seed(0)

    def _observations(self):
        return {
            k: torch.randn(spec.shape, generator=self.generator).to(self.obs_dtype)
            for k, spec in self.observation_spec.items()
        }

    def _reset(self, tensordict=None, **kwargs):
        out = TensorDict(self._observations(), batch_size=self.batch_size)
        out.set("done", torch.zeros(*self.batch_size, 1, dtype=torch.bool))
        out.set("terminated", torch.zeros(*self.batch_size, 1, dtype=torch.bool))
        return out

    def _step(self, tensordict):
        action = tensordict.get("action")
        self.received.append(action.clone())
        out = self._reset()
        out.set("joints_pos", action.to(self.obs_dtype))
        out.set("reward", torch.zeros(*self.batch_size, 1))
        return out

    def _set_seed(self, seed):
        self.generator.manual_seed(seed or 0)


class WideLatentPolicy(torch.nn.Module):
    """Samples latents well outside the +-3 box, so clipping is visible."""

    def forward(self, tensordict):
        batch = tensordict.batch_size
        return tensordict.set("action", 6.0 * torch.randn(*batch, EMBED))


@pytest.fixture(scope="module")
def checkpoint_path(tmp_path_factory):
    path, _ = write_mocapact_checkpoint(tmp_path_factory.mktemp("ckpt") / "model.ckpt", embed_size=EMBED)
    return path


@pytest.fixture(scope="module")
def decoder(checkpoint_path):
    return MocapActDecoder.from_checkpoint(checkpoint_path)


def raw_proprio(td):
    return torch.cat([td.get(k).float() for k in OBSERVATIONS], dim=-1)


def expected_targets(decoder, proprio, latent):
    with torch.no_grad():
        return decoder(proprio, latent.clamp(-3.0, 3.0))


def test_action_spec_is_latent_box(decoder):
    env = TransformedEnv(DummyWalkerEnv(), LowLevelDecoder(decoder))
    spec = env.action_spec
    assert isinstance(spec, Bounded)
    assert spec.shape == (N, EMBED)
    assert torch.all(spec.space.low == -3.0) and torch.all(spec.space.high == 3.0)
    assert env.observation_spec["decoder_proprio"].shape == (N, 205)
    assert env.base_env.action_spec.shape == (N, 56)


def test_max_latent_is_configurable(decoder):
    env = TransformedEnv(DummyWalkerEnv(), LowLevelDecoder(decoder, max_latent=1.5))
    assert torch.all(env.action_spec.space.high == 1.5)


@pytest.mark.parametrize("proprio_key", ["decoder_proprio", None])
def test_check_env_specs(decoder, proprio_key):
    check_env_specs(TransformedEnv(DummyWalkerEnv(), LowLevelDecoder(decoder, proprio_key=proprio_key)))


def test_collector_keeps_latent_and_env_gets_decoded_targets(decoder):
    base = DummyWalkerEnv()
    env = TransformedEnv(base, LowLevelDecoder(decoder))
    steps = 5
    collector = Collector(
        env,
        WideLatentPolicy(),
        frames_per_batch=N * steps,
        total_frames=N * steps,
        auto_register_policy_transforms=False,
    )
    data = next(iter(collector))
    collector.shutdown()

    latent = data["action"]
    assert latent.shape == (N, steps, EMBED)
    assert (latent.abs() > 3.0).any()  # the policy's own, unclipped sample is what PPO sees
    torch.testing.assert_close(data["decoder_proprio"], raw_proprio(data))
    targets = expected_targets(decoder, data["decoder_proprio"], latent)
    # The base env echoes what it received: decoded targets, not the latent.
    torch.testing.assert_close(data["next", "joints_pos"], targets)
    received = torch.stack(base.received[:steps], dim=1)
    torch.testing.assert_close(received, targets)
    assert received.abs().max() <= 1.0


def test_reads_raw_keys_without_proprio_key(decoder):
    env = TransformedEnv(DummyWalkerEnv(), LowLevelDecoder(decoder, proprio_key=None))
    data = env.rollout(4, WideLatentPolicy(), auto_reset=True)
    assert "decoder_proprio" not in data.keys()
    targets = expected_targets(decoder, raw_proprio(data), data["action"])
    torch.testing.assert_close(data["next", "joints_pos"], targets)


def test_decoder_sees_raw_observations_despite_later_normalization(decoder):
    # A later transform rescales joints_vel in place; the decoder must still get raw values.
    norm = ObservationNorm(loc=0.0, scale=10.0, in_keys=["joints_vel"], standard_normal=True)
    base = DummyWalkerEnv()
    env = TransformedEnv(base, Compose(LowLevelDecoder(decoder), norm))
    data = env.rollout(3, WideLatentPolicy(), auto_reset=True)
    assert not torch.allclose(data["joints_vel"], data["decoder_proprio"][..., 56:112])
    targets = expected_targets(decoder, data["decoder_proprio"], data["action"])
    torch.testing.assert_close(torch.stack(base.received, dim=1), targets)


def test_float64_observations(decoder):
    base = DummyWalkerEnv(obs_dtype=torch.float64)
    env = TransformedEnv(base, LowLevelDecoder(decoder))
    data = env.rollout(2, WideLatentPolicy(), auto_reset=True)
    assert data["decoder_proprio"].dtype == torch.float32
    assert base.received[0].dtype == torch.float32


def test_decoder_weights_stay_out_of_env_state_dict(decoder):
    transform = LowLevelDecoder(decoder)
    env = TransformedEnv(DummyWalkerEnv(), transform)
    assert not [k for k in env.state_dict() if "mlp" in k or "obs_mean" in k]


def test_moving_the_transform_moves_the_decoder(checkpoint_path):
    transform = LowLevelDecoder(MocapActDecoder.from_checkpoint(checkpoint_path))
    transform.to(torch.float64)  # .to(device) takes the same path (Module._apply)
    assert transform.decoder.obs_mean.dtype == torch.float64
    assert transform.decoder.mlp[0].weight.dtype == torch.float64


def test_wrong_action_size_is_reported(decoder):
    with pytest.raises(ValueError, match=r"shape \(3, 55\), the decoder outputs 56"):
        _ = TransformedEnv(DummyWalkerEnv(action_size=55), LowLevelDecoder(decoder)).action_spec


def test_missing_observation_is_reported(decoder):
    observations = {k: d for k, d in OBSERVATIONS.items() if k != "sensors_touch"}
    with pytest.raises(KeyError, match="sensors_touch"):
        _ = TransformedEnv(DummyWalkerEnv(observations=observations), LowLevelDecoder(decoder)).observation_spec
