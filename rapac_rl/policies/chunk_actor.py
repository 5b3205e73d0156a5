"""Run a chunking policy only where the executor asks for a chunk."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey


class ChunkActor(TensorDictModuleBase):
    """Calls ``module`` only on the rows whose ``request`` entry is true.

    An expensive chunk policy then runs once per request instead of once per control
    step, as with torchrl's :class:`~torchrl.modules.MultiStepActorWrapper`. Rows without a
    request get zeros in every output, so that rollouts stack: the executor reads the chunk
    only where it requested one. Where only some rows request, the module gets a tensordict
    of those rows holding its ``in_keys`` (the entries it declares it reads, those present);
    where all do, it gets the whole tensordict.

    With ``whole_batch=True`` the module runs on the whole tensordict whenever any row
    requests, and the rows without a request keep what it wrote there. That is cheaper
    where the module's cost hardly grows with the batch (a linear chunk head): indexing
    the requested rows then costs more than the rows it saves. A stochastic module draws
    its noise for every row then, so its chunks differ from those of the default.

    Args:
        module: a tensordict module that writes ``"action_chunk"`` (and possibly more keys).

    Keyword Args:
        request_key: the executor's request flag. Defaults to ``"request"``.
        whole_batch: run the module on every row when any requests. Defaults to False.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> calls = []
        >>> def plan(obs):
        ...     calls.append(obs.shape[0])
        ...     return obs.unsqueeze(-2).expand(-1, 8, 1).clone()
        >>> actor = ChunkActor(TensorDictModule(plan, in_keys=["observation"], out_keys=["action_chunk"]))
        >>> td = TensorDict(
        ...     {"observation": torch.ones(4, 1), "request": torch.tensor([[True], [False], [True], [False]])},
        ...     batch_size=[4],
        ... )
        >>> actor(td)["action_chunk"][:, 0, 0].tolist(), calls
        ([1.0, 0.0, 1.0, 0.0], [2])
    """

    def __init__(self, module: TensorDictModuleBase, *, request_key: NestedKey = "request", whole_batch: bool = False):
        super().__init__()
        self.module = module
        self.request_key = request_key
        self.whole_batch = whole_batch
        self.in_keys = [*module.in_keys, request_key]
        self.out_keys = list(module.out_keys)
        self._out_shapes: dict[NestedKey, tuple[torch.Size, torch.dtype]] = {}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        request = tensordict.get(self.request_key).reshape(tensordict.shape)
        answering = bool(request.any())
        if answering and (self.whole_batch or request.all()):
            out = self.module(tensordict)
            self._remember_shapes(out, out.ndim)
            return out
        if answering:
            answered = self.module(self._requested_rows(tensordict, request))
            self._remember_shapes(answered, 1)
        elif len(self._out_shapes) < len(self.out_keys):
            raise RuntimeError(
                "ChunkActor has not answered a request yet, so it does not know the shape of "
                f"{self.out_keys}; the first step after a reset must request a chunk"
            )
        for key in self.out_keys:
            shape, dtype = self._out_shapes[key]
            full = torch.zeros(*tensordict.shape, *shape, dtype=dtype, device=request.device)
            if answering:
                full[request] = answered.get(key)
            tensordict.set(key, full)
        return tensordict

    def _requested_rows(self, tensordict: TensorDictBase, request: torch.Tensor) -> TensorDictBase:
        """The module's inputs at the requested rows (``tensordict[request]`` reduced to its in_keys).

        Indexing only the entries the module reads costs a fraction of indexing the whole
        tensordict, which carries the executor's entries besides the observation.
        """
        rows = TensorDict(batch_size=[int(request.sum())], device=tensordict.device)
        for key in self.module.in_keys:
            value = tensordict.get(key, None)
            if value is not None:
                rows.set(key, value[request])
        return rows

    def _remember_shapes(self, out: TensorDictBase, batch_dims: int) -> None:
        for key in self.out_keys:
            value = out.get(key)
            self._out_shapes[key] = (value.shape[batch_dims:], value.dtype)
