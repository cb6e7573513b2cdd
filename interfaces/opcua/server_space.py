"""The address space of the virtual controller, built row by row from
:data:`~interfaces.opcua.model.NODES`, and its variables refreshed from the backend's
measurements after every command. The second layer of
:class:`~interfaces.opcua.server.CellServer`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from interfaces.opcua import model as m
from interfaces.opcua.server_backend import _BackendHost


class _AddressSpace(_BackendHost):
    """Builds and refreshes the address space; a method node's callback is
    :meth:`_dispatch` (the methods layer)."""

    if TYPE_CHECKING:

        async def _dispatch(self, row: m.Node, raw: Sequence[Any]) -> Any: ...

    def _initial(self, key: str) -> Any:
        """The value a variable starts with (the measured ones follow at refresh)."""
        values = {
            "joint_names": list(self.joint_names),
            "lower": [float(x) for x in self.robot.lower_rad],
            "upper": [float(x) for x in self.robot.upper_rad],
            "max_velocity": [float(x) for x in self.robot.max_velocity_rad_s],
            "state": m.STATE_IDLE,
            "held": 0,
            "backend": self.interface,
            "seed": self.seed,
            "error": "",
            "owner": "",
            "n_parts": int(self.product.n_parts),
            "n_tls": int(self.cell.tls),
            "tl": [0] * int(self.cell.tls),
            "mounted": [0],  # placeholders fix the array type; refresh writes the values
            "time": 0.0,
        }
        return values.get(key.split(":")[0], 0.0)

    async def _build(self, server: Any) -> None:
        """The address space, row by row from :data:`~interfaces.opcua.model.NODES`."""
        from asyncua import ua

        idx = await server.register_namespace(m.NAMESPACE_URI)
        vt = ua.VariantType

        def nid(path: Sequence[str]) -> Any:
            # asyncua annotates the identifier with its ua.String class; it takes a str.
            return ua.NodeId(m.node_id_string(path), idx)  # type: ignore[arg-type]

        def arg(a: m.Arg) -> Any:
            out = ua.Argument()
            out.Name = a.name
            out.DataType = ua.NodeId(getattr(ua.ObjectIds, a.vtype))
            out.ValueRank = 1 if a.array else -1
            out.ArrayDimensions = [0] if a.array else []
            out.Description = ua.LocalizedText(a.doc)
            return out

        async def unit(node: Any, path: tuple[str, ...], spec: tuple[str, str, str]) -> None:
            code, short, long_name = spec
            eu = ua.EUInformation(
                NamespaceUri=m.UNECE_NAMESPACE,
                UnitId=m.unece_unit_id(code),
                DisplayName=ua.LocalizedText(short),
                Description=ua.LocalizedText(long_name),
            )
            await node.add_property(
                nid((*path, "EngineeringUnits")), ua.QualifiedName("EngineeringUnits", 0), eu
            )

        by_path: dict[tuple[str, ...], Any] = {}
        for key, row, path in m.address_space(self.robot_name, self.joint_names):
            parent = by_path.get(path[:-1], server.nodes.objects)
            name = ua.QualifiedName(path[-1], idx)
            if row.kind == m.FOLDER:
                node = await parent.add_folder(nid(path), name)
            elif row.kind == m.OBJECT:
                node = await parent.add_object(nid(path), name)
            elif row.kind == m.VARIABLE:
                vtype = getattr(vt, row.vtype)
                node = await parent.add_variable(
                    nid(path), name, ua.Variant(self._initial(key), vtype)
                )
                if row.array:
                    await node.write_value_rank(1)
                    await node.write_array_dimensions([0])
                if row.unit is not None:
                    await unit(node, path, row.unit)
            else:
                node = await parent.add_method(
                    nid(path), name, self._handler(row), [arg(a) for a in row.args], []
                )
            if row.doc:
                await node.write_attribute(
                    ua.AttributeIds.Description,
                    ua.DataValue(ua.Variant(ua.LocalizedText(row.doc), vt.LocalizedText)),
                )
            by_path[path] = node
            self._nodes[key] = (node, row)

    def _handler(self, row: m.Node) -> Callable[..., Any]:
        # asyncua awaits a method callback only if it is a coroutine function, and passes
        # the arguments as they came: any count, any type (checked in _dispatch).
        async def call(parent: Any, *args: Any) -> Any:
            return await self._dispatch(row, args)

        return call

    async def _write(self, key: str, value: Any) -> None:
        from asyncua import ua

        node, row = self._nodes[key]
        await self._server.write_attribute_value(
            node.nodeid, ua.DataValue(ua.Variant(value, getattr(ua.VariantType, row.vtype)))
        )

    async def _refresh(self) -> None:
        """Copy the backend's measurements into the variables."""
        backend = self._require_backend()

        def measure() -> tuple[Any, Any, float]:
            return backend.read_joint_state(), backend.observe(), float(backend.sim_time_s)

        js, obs, t = await self._in_worker(measure)
        for joint, q, dq in zip(
            self.joint_names, js.positions_rad, js.velocities_rad_s, strict=True
        ):
            await self._write(f"q:{joint}", float(q))
            await self._write(f"dq:{joint}", float(dq))
        await self._write("tl", [int(p) for p in obs.tl_parts])
        await self._write("mounted", [int(p) for p in obs.mounted_parts])
        await self._write("held", int(obs.held_part))
        await self._write("time", t)
        await self._write("seed", self.seed)
