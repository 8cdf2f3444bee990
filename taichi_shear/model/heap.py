"""An indexed binary min-heap per replica, as Taichi functions (the relaxation's queue).

Replica b owns its stretch of the flat arrays hkey (keys), hnode (the node at each heap
slot) and hpos (each node's slot, -1 outside the heap), from its offset o in the padded
layout (layout.py), and hsize[b], its size. The key is f = g + h in the search, h in the
repair. Built per precision `fp` by `heap_funcs`, like the kernels that use it.
"""
import taichi as ti

__all__ = ["heap_funcs"]


def heap_funcs(fp):
    """(heap_set, heap_pop) as ti.funcs for keys of precision fp."""
    INF = float("inf")

    @ti.func
    def heap_swap(o, k1, k2, hkey: ti.template(), hnode: ti.template(), hpos: ti.template()):
        key1, node1 = hkey[o + k1], hnode[o + k1]
        hkey[o + k1] = hkey[o + k2]
        hnode[o + k1] = hnode[o + k2]
        hpos[o + hnode[o + k1]] = k1
        hkey[o + k2] = key1
        hnode[o + k2] = node1
        hpos[o + node1] = k2

    @ti.func
    def sift_up(o, k0, hkey: ti.template(), hnode: ti.template(), hpos: ti.template()):
        k = k0
        while k > 0:
            parent = (k - 1) // 2
            if hkey[o + k] < hkey[o + parent]:
                heap_swap(o, k, parent, hkey, hnode, hpos)
                k = parent
            else:
                break

    @ti.func
    def sift_down(o, k0, size, hkey: ti.template(), hnode: ti.template(), hpos: ti.template()):
        k = k0
        while 2 * k + 1 < size:
            child = 2 * k + 1
            if child + 1 < size and hkey[o + child + 1] < hkey[o + child]:
                child += 1
            if hkey[o + child] < hkey[o + k]:
                heap_swap(o, k, child, hkey, hnode, hpos)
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
                hkey[o + k] = key
                hnode[o + k] = node
                hpos[o + node] = k
                sift_up(o, k, hkey, hnode, hpos)
        else:
            old = hkey[o + k]
            hkey[o + k] = key
            if key < old:
                sift_up(o, k, hkey, hnode, hpos)
            else:
                sift_down(o, k, hsize[b], hkey, hnode, hpos)

    @ti.func
    def heap_pop(b, o, hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
                 hsize: ti.template()):
        node = hnode[o]
        hpos[o + node] = -1
        last = hsize[b] - 1
        hsize[b] = last
        if last > 0:
            hkey[o] = hkey[o + last]
            hnode[o] = hnode[o + last]
            hpos[o + hnode[o]] = 0
            sift_down(o, 0, last, hkey, hnode, hpos)
        return node

    return heap_set, heap_pop
