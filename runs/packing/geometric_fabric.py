"""Fabric of the geometric contacts (centre distance minus radii below 1e-6 and 1e-4 d) of the
last snapshot of each nscd HDF5 file: solid fraction, Z, anisotropy 2 (l1 - l2) / (l1 + l2) of <n n>
and the angle of its major axis (needs scipy).

    /usr/bin/python3 runs/packing/geometric_fabric.py FILE.h5 ...
"""
import h5py, numpy as np, sys
from scipy.spatial import cKDTree
for p in sys.argv[1:]:
  f=h5py.File(p,'r'); g=f['snapshots'][sorted(f['snapshots'].keys())[-1]]
  x=g['particles']['x'][()]; r=g['particles']['radius'][()]; Lx=g.attrs['box'][1]-g.attrs['box'][0]; H=g['walls']['pos'][()][1]
  P=x[:,:2].copy(); P[:,0]%=Lx
  t=cKDTree(P, boxsize=[Lx, 1e9]); pairs=t.query_pairs(1.05, output_type='ndarray')
  dv=P[pairs[:,1]]-P[pairs[:,0]]; dv[:,0]=(dv[:,0]+Lx/2)%Lx-Lx/2; d=np.linalg.norm(dv,axis=1)
  gp=d-r[pairs[:,0]]-r[pairs[:,1]]
  for tol in (1e-6,1e-4):
    n=dv[gp<tol]/d[gp<tol,None]; F=(n[:,:,None]*n[:,None,:]).mean(0); l,v=np.linalg.eigh(F)
    print(p, 'phi %.4f'%(np.pi*(r**2).sum()/(Lx*H)), 'tol',tol,'Z %.3f'%(2*len(n)/len(r)), 'aniso %.4f'%(2*(l[1]-l[0])/(l[1]+l[0])), 'angle %.0f'%(np.degrees(np.arctan2(v[1,1],v[0,1]))%180))
