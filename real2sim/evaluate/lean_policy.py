"""MaskablePPO with a leaner update phase, for the several-env path.

PPO's update dominates training here (10 epochs of 64-step minibatches per 2,048 steps, each a
few dozen tiny torch ops whose per-call cost, not their arithmetic, sets the time). Two places
spend most of it for nothing:

- sb3-contrib's ``evaluate_actions`` builds a Categorical from the logits, masks it and builds a
  second one (two normalisations and their backward passes), then the entropy through the
  distribution's cached properties. :class:`LeanMaskablePolicy` does the same computation with
  a mask, one ``log_softmax`` and a gather, and the entropy only when it weighs in the loss
  (the default ``ent_coef`` is 0: a term times 0 adds nothing to the gradient).
- MaskablePPO's ``train`` walks the module tree for the parameters at every minibatch (for the
  gradient clipping) and logs five figures per minibatch that nobody reads.
  :class:`LeanMaskablePPO` collects the parameters once and clips with one fused norm.

The loss, its gradient, the clipping, the optimiser and the minibatch order are MaskablePPO's
with its defaults (which these classes check); the numbers differ only in rounding. Acting
(``predict``, the rollouts) is sb3-contrib's own.

Imports sb3-contrib: import this module only where a policy is trained or loaded.
"""

from __future__ import annotations

from typing import Any

import torch
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from torch.nn import functional

MASKED_LOGIT = -1e8
"""What sb3-contrib sets a forbidden move's logit to (its HUGE_NEG)."""


class LeanMaskablePolicy(MaskableActorCriticPolicy):
    """``MlpPolicy`` of MaskablePPO whose ``evaluate_actions`` takes one normalisation."""

    def evaluate_actions(
        self, obs: torch.Tensor, actions: torch.Tensor, action_masks: Any = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        values, log_prob, entropy = self.evaluate_for_update(obs, actions, action_masks, True)
        assert entropy is not None
        return values, log_prob, entropy

    def evaluate_for_update(
        self, obs: torch.Tensor, actions: torch.Tensor, action_masks: Any, with_entropy: bool
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Values, log-probabilities of ``actions`` and (``with_entropy``) entropies."""
        features = self.extract_features(obs)
        if self.share_features_extractor:
            latent_pi, latent_vf = self.mlp_extractor(features)
        else:
            pi_features, vf_features = features
            latent_pi = self.mlp_extractor.forward_actor(pi_features)
            latent_vf = self.mlp_extractor.forward_critic(vf_features)
        logits = self.action_net(latent_pi)
        allowed = None
        if action_masks is not None:
            allowed = torch.as_tensor(action_masks, dtype=torch.bool, device=logits.device)
            allowed = allowed.reshape(logits.shape)
            logits = logits.masked_fill(~allowed, MASKED_LOGIT)
        log_probabilities = torch.log_softmax(logits, dim=-1)
        log_prob = log_probabilities.gather(-1, actions.long().reshape(-1, 1)).squeeze(-1)
        values = self.value_net(latent_vf)
        if not with_entropy:
            return values, log_prob, None
        p_log_p = log_probabilities.exp() * log_probabilities
        if allowed is not None:
            # A forbidden move's probability is not exactly 0: it must add no entropy.
            p_log_p = p_log_p.masked_fill(~allowed, 0.0)
        return values, log_prob, -p_log_p.sum(-1)


class LeanMaskablePPO(MaskablePPO):
    """MaskablePPO whose ``train`` (one update phase) takes fewer torch calls per minibatch."""

    def train(self) -> None:
        # The defaults this loop implements (real2sim never sets them otherwise).
        if not (
            isinstance(self.policy, LeanMaskablePolicy)
            and self.clip_range_vf is None
            and self.target_kl is None
            and self.normalize_advantage
        ):
            raise ValueError("LeanMaskablePPO implements MaskablePPO's default update only")
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        parameters = list(policy.parameters())
        with_entropy = self.ent_coef != 0
        for _ in range(self.n_epochs):
            for batch in self.rollout_buffer.get(self.batch_size):
                values, log_prob, entropy = policy.evaluate_for_update(
                    batch.observations,
                    batch.actions.long().flatten(),
                    batch.action_masks,
                    with_entropy,
                )
                advantages = batch.advantages
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = torch.exp(log_prob - batch.old_log_prob)
                clipped = torch.clamp(ratio, 1 - clip_range, 1 + clip_range)
                policy_loss = -torch.min(advantages * ratio, advantages * clipped).mean()
                value_loss = functional.mse_loss(batch.returns, values.flatten())
                loss = policy_loss + self.vf_coef * value_loss
                if entropy is not None:
                    loss = loss - self.ent_coef * entropy.mean()
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(parameters, self.max_grad_norm, foreach=True)
                policy.optimizer.step()
            self._n_updates += 1
