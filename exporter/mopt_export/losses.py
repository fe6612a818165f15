"""The MOPT paper's training losses (section III): weighted per-pixel log loss (semantic), the batch-hard
triplet loss (tracking). The Mask R-CNN losses come from torchvision's RPN and RoIHeads (train_model.py)."""
import torch
import torch.nn.functional as F

VOID = 255


def semantic_loss(logits: torch.Tensor, target: torch.Tensor, top_fraction: float = 0.25,
                  class_weights=None) -> torch.Tensor:
    """Weighted per-pixel log loss in the form EfficientPS trains with (loss max-pooling, Bulo et al. 2017, as
    bootstrapped cross-entropy): w_ij = 1 / (k n) on the k worst (highest-loss) valid pixels of each image,
    0 elsewhere, k = top_fraction of the valid pixels. Void (255) pixels never count. `class_weights` [C]
    scales each pixel's loss by its true class's weight before the top-k selection.
    logits [N, C, H, W], target [N, H, W] int64."""
    per_pixel = F.cross_entropy(logits, target, weight=class_weights, ignore_index=VOID, reduction="none")
    losses = []
    for i in range(logits.shape[0]):
        valid = per_pixel[i][target[i] != VOID]
        if valid.numel() == 0:
            losses.append(per_pixel[i].sum() * 0.0)
            continue
        k = max(1, int(valid.numel() * top_fraction))
        losses.append(valid.topk(k).values.mean())
    return torch.stack(losses).mean()


def balanced_class_weights(counts: torch.Tensor, power: float = 0.5, cap: float = 4.0) -> torch.Tensor:
    """Per-class weights (median frequency / frequency) ** power, clipped to [1, cap]: rare, thin classes
    (poles, signs) weigh more, common ones stay at 1. The median is over the present classes (torch's: the
    lower middle value for an even count); absent classes get 1. counts [C] pixel counts."""
    counts = counts.double()
    present = counts > 0
    if not present.any():
        return torch.ones_like(counts, dtype=torch.float32)
    med = counts[present].median()
    w = torch.ones_like(counts)
    w[present] = (med / counts[present]).pow(power)
    return w.clamp(1.0, cap).float()


def batch_hard_triplet_loss(emb: torch.Tensor, track_ids: torch.Tensor, classes: torch.Tensor,
                            margin: float = 0.2) -> torch.Tensor:
    """The paper's Eq. (3) (Hermans et al. 2017): for every segment s, the farthest segment of the same class
    and track ID minus the nearest segment of the same class with another track ID, plus the margin, clipped
    at 0; averaged over the segments that have such a negative. emb [S, D]; track_ids, classes [S]."""
    if emb.shape[0] < 2:
        return emb.sum() * 0.0
    # Euclidean distance; the small epsilon keeps the gradient finite on the diagonal.
    d = (emb[:, None, :] - emb[None, :, :]).pow(2).sum(-1).add(1e-12).sqrt()
    same_cls = classes[:, None] == classes[None, :]
    same_id = same_cls & (track_ids[:, None] == track_ids[None, :])
    neg = same_cls & ~same_id
    has_neg = neg.any(1)
    if not has_neg.any():
        return emb.sum() * 0.0
    hardest_pos = torch.where(same_id, d, torch.zeros_like(d)).max(1).values
    hardest_neg = torch.where(neg, d, torch.full_like(d, float("inf"))).min(1).values
    loss = F.relu(hardest_pos - hardest_neg + margin)
    return loss[has_neg].mean()
