#!/usr/bin/env python3
"""Lists source files over 650 lines and functions over 120 (docs/architecture.md, "Code size")."""
import re,sys,os,subprocess
repo=os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
files=subprocess.check_output(['git','ls-files','*.rs'],cwd=repo).decode().split()
fnre=re.compile(r'^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(unsafe\s+)?(extern\s+"C"\s+)?fn\s+(\w+)')
out=[]
for f in files:
    p=os.path.join(repo,f)
    if not os.path.exists(p): continue
    lines=open(p).read().split('\n')
    n=len(lines)
    if n>650: out.append(('FILE',n,f))
    intest=False
    i=0
    while i<n:
        l=lines[i]
        if re.match(r'^\s*#\[cfg\(test\)\]',l): intest=True
        m=fnre.match(l)
        if m:
            depth=0;started=False;j=i
            while j<n:
                s=re.sub(r'"(\\.|[^"\\])*"','',lines[j]); s=re.sub(r"'(\\.|[^'\\])'",'',s); s=s.split('//')[0]
                for ch in s:
                    if ch=='{': depth+=1;started=True
                    elif ch=='}': depth-=1
                if started and depth<=0: break
                if not started and s.rstrip().endswith(';'): break
                j+=1
            ln=j-i+1
            if ln>120 and started: out.append(('FN',ln,f+':'+str(i+1)+' '+m.group(6)+(' (test)' if intest or '/tests/' in f or f.startswith('tests/') else '')))
            i=j+1 if started else i+1
            continue
        i+=1
for o in sorted(out,key=lambda x:-x[1]): print(*o)
