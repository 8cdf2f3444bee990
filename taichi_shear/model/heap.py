"""An indexed binary min-heap per replica, as Taichi functions (the relaxation's queue).

Each replica b owns row b of hkey (keys) and hnode (the node at each heap slot), its
stretch of the flat hpos (each node's slot, -1 outside the heap; o = the replica's offset,
layout.py), and hsize[b], its size. The key is f = g + h in the search, h in the
repair. Built per precision `fp` by `heap_funcs`, like the kernels that use it.
"""
import taichi as ti

__all__ = ["heap_funcs"]


def heap_funcs(fp):
    """(heap_set, heap_pop) as ti.funcs for keys of precision fp."""
    INF = float("inf")

    @ti.func
    def heap_swap(b, o, k1, k2, hkey: ti.template(), hnode: ti.template(), hpos: ti.template()):
        key1, node1 = hkey[b, k1], hnode[b, k1]
        hkey[b, k1] = hkey[b, k2]
        hnode[b, k1] = hnode[b, k2]
        hpos[o + hnode[b, k1]] = k1
        hkey[b, k2] = key1
        hnode[b, k2] = node1
        hpos[o + node1] = k2

    @ti.func
    def sift_up(b, o, k0, hkey: ti.template(), hnode: ti.template(), hpos: ti.template()):
        k = k0
        while k > 0:
            parent = (k - 1) // 2
            if hkey[b, k] < hkey[b, parent]:
                heap_swap(b, o, k, parent, hkey, hnode, hpos)
                k = parent
            else:
                break

    @ti.func
    def sift_down(b, o, k0, size, hkey: ti.template(), hnode: ti.template(), hpos: ti.template()):
        k = k0
        while 2 * k + 1 < size:
            child = 2 * k + 1
            if child + 1 < size and hkey[b, child + 1] < hkey[b, child]:
                child += 1
            if hkey[b, child] < hkey[b, k]:
                heap_swap(b, o, k, child, hkey, hnode, hpos)
                k = child
            else:
                break

    @ti.func
    def heap_set(b, o, node, key, hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
                 hsize: ti.template()):
        """Insert node with `key`, or move it to `key` if already queued."""
        k = hpos[o + node]
        if k < 0:
            if key < ti.cast(INF, fp):      # an unknown node waits outside the heap
                k = hsize[b]
                hsize[b] += 1
                hkey[b, k] = key
                hnode[b, k] = node
                hpos[o + node] = k
                sift_up(b, o, k, hkey, hnode, hpos)
        else:
            old = hkey[b, k]
            hkey[b, k] = key
            if key < old:
                sift_up(b, o, k, hkey, hnode, hpos)
            else:
                sift_down(b, o, k, hsize[b], hkey, hnode, hpos)

    @ti.func
    def heap_pop(b, o, hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
                 hsize: ti.template()):
        node = hnode[b, 0]
        hpos[o + node] = -1
        last = hsize[b] - 1
        hsize[b] = last
        if last > 0:
            hkey[b, 0] = hkey[b, last]
            hnode[b, 0] = hnode[b, last]
            hpos[o + hnode[b, 0]] = 0
            sift_down(b, o, 0, last, hkey, hnode, hpos)
        return node

    return heap_set, heap_pop
